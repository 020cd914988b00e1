"""
Arm-free quiet standing (paper 003): the 12-DOF closed-chain model, Nakamura's method, Table I.

Modules: ``model`` (the Pinocchio model and its degrees of freedom), ``closed_chain`` (constrained
forward dynamics with Baumgarte stabilisation and anatomical joint limits), ``nakamura``
(equation (2)-(3): W, the active and passive Jacobians, reduced dynamics), ``table1`` (the rank
analysis of the 28 combinations, a command) and ``section_v`` (the closed-loop simulation of
section V with any torque controller, its figures and a plot like Figure 3).

What other packages use (fes_control's model-based quiet-standing controller, docs/contracts.md)
is named here, so that they depend on this face and not on the modules behind it.
"""

from fes_plant_sim.quiet_standing import nakamura, section_v
from fes_plant_sim.quiet_standing.closed_chain import ChainParameters, ClosedChain
from fes_plant_sim.quiet_standing.model import DOF_NAMES, QuietStandingModel
from fes_plant_sim.quiet_standing.table1 import PAPER_TABLE_I

__all__ = ['ChainParameters', 'ClosedChain', 'DOF_NAMES', 'nakamura', 'PAPER_TABLE_I',
           'QuietStandingModel', 'section_v']
