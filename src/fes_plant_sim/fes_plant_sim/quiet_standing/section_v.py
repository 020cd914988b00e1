"""
Paper 003 section V: the closed-loop quiet-standing simulation, its figures and Figure 3.

Upright start at rest; the wrench ``[-70.71, 0, -70.71, 10, 10, 10]`` (N, Nm) at the HAT COM for
0.5 s ("100 N ... at 45 deg between -x_w and -z_w" plus the HAT's internal disturbances), 5 s
in all, with any torque law (fes_control's PD plus gravity compensation for the paper's run).

The paper's world axes are in its Fig. 1, which the text available here does not show. Two
readings, both offered (``PAPER_FRAMES``): 'forward' (x_w forward, y_w to the left, the
usual gait convention) and 'lateral' (x_w to the right, from leg A to leg B, y_w forward). Only
'lateral' reproduces the paper's reported maxima (about 88 Nm at the right hip abduction p4 and
45 Nm at the ankle): a push along the A/P axis loads the hip abductors hardly at all, so
'lateral' is the default; the report prints which was used.

The ideal-FES assumption of the paper holds: the law's torques are applied as they are.
"""

from dataclasses import dataclass
import math
import pathlib
from typing import Dict, List, Optional, Union

from fes_plant_sim.quiet_standing.closed_chain import ClosedChain, pulse, TorqueLaw, Trace
from fes_plant_sim.quiet_standing.model import PAPER_DOFS
import numpy as np

# Paper 003 section V.
PAPER_WRENCH = np.array([-70.71, 0.0, -70.71, 10.0, 10.0, 10.0])
PUSH_S = 0.5
DURATION_S = 5.0
# RK4 step: the stiffest closed-loop mode (Kv over the smallest eigenvalue of M_hat, about
# 0.08 kg m^2 for case VI) is ~4000 1/s, so 0.5 ms keeps RK4 stable (|lambda| dt = 2 < 2.78);
# paper 003 used 0.2 ms with an Adams method.
DT_S = 5e-4
RECORD_EVERY = 10
# Convergence: every joint back within this of the equilibrium for the rest of the run.
CONVERGED_DEG = 0.5

# Paper axes (columns: x_w, y_w, z_w) in this model's world (x forward, y left, z up).
PAPER_FRAMES: Dict[str, np.ndarray] = {
    'forward': np.eye(3),
    'lateral': np.array([[0.0, 1.0, 0.0],
                         [-1.0, 0.0, 0.0],
                         [0.0, 0.0, 1.0]]),
}

# What paper 003 section V reports (text; Fig. 3 is not available as numbers).
PAPER_RESULTS = {
    'convergence_s': 2.0,                # "converged ... within 2 s"
    'max_displacement_deg': 5.0,         # all but hip rotation "did not exceed 5 deg"
    'max_hip_rotation_deg': 10.0,        # q6, p6 "up to 10 deg"
    'max_hip_abduction_torque_nm': 88.0,  # "approximately 88 Nm at p4"
    'max_ankle_torque_nm': 45.0,         # "maximum ankle flexion torque of 45 Nm"
}


def world_wrench(frame: str, paper_wrench: np.ndarray = PAPER_WRENCH) -> np.ndarray:
    """Return a paper-frame wrench [f; m] in this model's world axes."""
    try:
        rotation = PAPER_FRAMES[frame]
    except KeyError:
        raise ValueError(f'unknown paper frame {frame!r}; known: {sorted(PAPER_FRAMES)}') \
            from None
    wrench = np.asarray(paper_wrench, dtype=float)
    return np.concatenate([rotation @ wrench[:3], rotation @ wrench[3:]])


@dataclass
class SectionVRun:
    """One section V run: the trace, the applied wrench (world axes) and the reading used."""

    trace: Trace
    wrench: np.ndarray
    frame: str
    chain: ClosedChain


def simulate(law: TorqueLaw, frame: str = 'lateral', dt_s: float = DT_S,
             duration_s: float = DURATION_S, record_every: int = RECORD_EVERY) -> SectionVRun:
    """Run section V with ``law`` (which must carry its ``chain``, as PdGravityLaw does)."""
    chain = law.chain
    wrench = world_wrench(frame)
    trace = chain.simulate(law, duration_s, dt_s, wrench=pulse(wrench, 0.0, PUSH_S),
                           record_every=record_every)
    return SectionVRun(trace, wrench, frame, chain)


def convergence_time_s(trace: Trace, tolerance_deg: float = CONVERGED_DEG) -> float:
    """Return the time after which every joint stays within ``tolerance_deg`` of zero."""
    outside = np.degrees(np.abs(trace.q)).max(axis=1) > tolerance_deg
    if not outside.any():
        return 0.0
    last = int(np.nonzero(outside)[0][-1])
    if last + 1 >= len(trace.t):
        return math.inf
    return float(trace.t[last + 1])


@dataclass(frozen=True)
class DofFigures:
    """Per-DOF figures of a run: peak |angle| (deg) and peak |control torque| (Nm)."""

    paper: str
    name: str
    max_displacement_deg: float
    max_torque_nm: float


def dof_figures(run: SectionVRun) -> List[DofFigures]:
    """Return the per-DOF peaks in paper order."""
    standing = run.chain.standing
    out = []
    for dof in PAPER_DOFS:
        i = standing.index(dof.name)
        out.append(DofFigures(dof.paper, dof.name,
                              float(np.degrees(np.abs(run.trace.q[:, i]).max())),
                              float(np.abs(run.trace.control_torque[:, i]).max())))
    return out


def summary(run: SectionVRun) -> Dict[str, float]:
    """Return the figures paper 003 reports, measured on ``run``."""
    figures = {f.name: f for f in dof_figures(run)}
    rotation = [f.max_displacement_deg for n, f in figures.items() if n.startswith('hip_rot')]
    others = [f.max_displacement_deg for n, f in figures.items()
              if not n.startswith('hip_rot')]
    ankle = [figures[f'ankle_{side}'].max_torque_nm for side in ('left', 'right')]
    return {
        'convergence_s': convergence_time_s(run.trace),
        'max_displacement_deg': max(others),
        'max_hip_rotation_deg': max(rotation),
        'max_hip_abduction_torque_nm': max(figures[f'hip_abduction_{s}'].max_torque_nm
                                           for s in ('left', 'right')),
        'max_ankle_torque_nm': max(ankle),
        'max_foot_drift_mm': 1e3 * float(run.trace.foot_position_error_m.max()),
        'max_foot_rotation_drift_deg':
            math.degrees(float(run.trace.foot_rotation_error_rad.max())),
    }


def format_report(run: SectionVRun) -> str:
    """Return the per-DOF table and the comparison with paper 003's reported figures."""
    lines = [f'Paper 003 section V: push {np.array2string(PAPER_WRENCH, precision=2)} (N, Nm, '
             f"paper axes, reading '{run.frame}' = world "
             f'{np.array2string(run.wrench, precision=2)}) for {PUSH_S} s, '
             f'{run.trace.t[-1]:.1f} s in all',
             f'{"DOF":<4} {"joint":<22} {"max |q| deg":>11} {"max |u| Nm":>11}']
    for f in dof_figures(run):
        lines.append(f'{f.paper:<4} {f.name:<22} {f.max_displacement_deg:11.2f} '
                     f'{f.max_torque_nm:11.1f}')
    measured = summary(run)
    labels = {
        'convergence_s': ('convergence time (all joints within 0.5 deg), s', 'within'),
        'max_displacement_deg': ('max displacement except hip rotation, deg', 'under'),
        'max_hip_rotation_deg': ('max hip rotation, deg', 'up to'),
        'max_hip_abduction_torque_nm': ('max hip abduction/adduction torque, Nm', 'about'),
        'max_ankle_torque_nm': ('max ankle torque, Nm', 'about'),
    }
    lines.append(f'{"figure":<52} {"here":>8}   paper')
    for key, (label, word) in labels.items():
        lines.append(f'{label:<52} {measured[key]:8.2f}   {word} {PAPER_RESULTS[key]:g}')
    lines.append(f'{"right-foot drift (max over the run), mm":<52} '
                 f'{measured["max_foot_drift_mm"]:8.2e}   (feet fixed)')
    return '\n'.join(lines)


def plot_figure3(run: SectionVRun, path: Union[str, pathlib.Path],
                 title: Optional[str] = None) -> None:
    """Write a plot like paper 003's Figure 3: (a) joint variables, (b) active-DOF torques."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    standing = run.chain.standing
    t = run.trace.t
    figure, axes = pyplot.subplots(3, 1, figsize=(9, 10), sharex=True)
    for axis, leg in zip(axes[:2], ('left', 'right')):
        for dof in PAPER_DOFS:
            if dof.leg == leg:
                axis.plot(t, np.degrees(run.trace.q[:, standing.index(dof.name)]),
                          label=f'{dof.paper} {dof.name}')
        axis.set_ylabel('angle (deg)')
        axis.set_title(f'(a) joint variables, leg {"A" if leg == "left" else "B"} ({leg})')
        axis.legend(fontsize=7, ncol=3)
        axis.grid(True, alpha=0.3)
    torque = run.trace.control_torque
    for dof in PAPER_DOFS:
        column = torque[:, standing.index(dof.name)]
        if np.any(column != 0.0):
            axes[2].plot(t, column, label=f'{dof.paper} {dof.name}')
    axes[2].set_ylabel('torque (Nm)')
    axes[2].set_xlabel('time (s)')
    axes[2].set_title('(b) control torque at the active DOF (PD plus gravity compensation)')
    axes[2].legend(fontsize=7, ncol=3)
    axes[2].grid(True, alpha=0.3)
    for axis in axes:
        axis.axvspan(0.0, PUSH_S, color='0.9', zorder=0)
    figure.suptitle(title or f"Paper 003 section V, case VI, reading '{run.frame}' "
                    '(grey: push)')
    figure.tight_layout()
    figure.savefig(str(path), dpi=110)
    pyplot.close(figure)
