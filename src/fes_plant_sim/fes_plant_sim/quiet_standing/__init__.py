"""
Arm-free quiet standing (paper 003): the 12-DOF closed-chain model, Nakamura's method, Table I.

Modules: ``model`` (the Pinocchio model and its degrees of freedom), ``closed_chain`` (constrained
forward dynamics with Baumgarte stabilisation and anatomical joint limits), ``nakamura``
(equation (2)-(3): W, the active and passive Jacobians, reduced dynamics), ``table1`` (the rank
analysis of the 28 combinations, a command) and ``section_v`` (the closed-loop simulation of
section V with any torque controller, its figures and a plot like Figure 3).
"""
