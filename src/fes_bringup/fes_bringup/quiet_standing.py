"""
``./fes bench quiet_standing``: paper 003's section V with PD plus gravity compensation.

The closed-loop simulation of fes_plant_sim.quiet_standing.section_v (case VI, pushed at the HAT
COM for 0.5 s) under fes_control's PD plus gravity compensation law, its figures and a plot like
the paper's Figure 3, and the same law replayed through the stimulation channels: how much of
each demanded torque the eight channels and the muscle model can deliver.
"""

import argparse
import pathlib
import sys
import time
from typing import Dict, Optional, Sequence, Tuple

from fes_common.host import describe_machine
from fes_control.controllers import pd_gravity
from fes_plant_sim.quiet_standing import ChainParameters, ClosedChain, DOF_NAMES
from fes_plant_sim.quiet_standing import QuietStandingModel, section_v
import numpy as np


def replay_through_channels(controller: pd_gravity.PdGravityController,
                            run: section_v.SectionVRun) -> Dict[str, Tuple[float, float]]:
    """
    Return, per active DOF, (peak demanded |torque|, share of the demand the pulses deliver).

    The controller is replayed on the run's ideal-FES trajectory (open loop: the trajectory
    is not re-simulated with the muscles); the share is the integral of the delivered |torque|
    over that of the demanded |torque|.
    """
    standing = controller.standing
    names = controller.law.split.active_names
    demanded = {n: [] for n in names}
    delivered = {n: [] for n in names}
    controller.reset()
    for t, q, v in zip(run.trace.t, run.trace.q, run.trace.v):
        angles = {n: float(q[standing.index(n)]) for n in DOF_NAMES}
        rates = {n: float(v[standing.index(n)]) for n in DOF_NAMES}
        controller.step(float(t), angles, rates)
        for name, torque in zip(names, controller.torques_nm):
            demanded[name].append(abs(float(torque)))
            delivered[name].append(abs(controller.delivered_torque_nm.get(name, 0.0)))
    out = {}
    for name in names:
        total = float(np.trapezoid(demanded[name], run.trace.t))
        given = float(np.trapezoid(delivered[name], run.trace.t))
        out[name] = (max(demanded[name]), given / total if total > 0.0 else 1.0)
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run paper 003's section V with PD plus gravity compensation and print its figures."""
    parser = argparse.ArgumentParser(description='Paper 003 section V: case VI under PD plus '
                                     'gravity compensation, pushed at the HAT COM for 0.5 s.')
    parser.add_argument('--frame', choices=sorted(section_v.PAPER_FRAMES), default='lateral',
                        help="paper's x_w axis: 'lateral' (to the right, the default) or "
                        "'forward'")
    parser.add_argument('--plot', type=pathlib.Path, default=None,
                        help='write a plot like Figure 3 to this PNG')
    parser.add_argument('--dt', type=float, default=section_v.DT_S, help='RK4 step, s')
    parser.add_argument('--config', type=pathlib.Path, default=None,
                        help='controller parameters (default config/controllers/'
                        'quiet_standing.yaml) for the replay through the channels')
    args = parser.parse_args(argv)
    law = pd_gravity.PdGravityLaw(ClosedChain(QuietStandingModel(), ChainParameters()))
    start = time.perf_counter()
    run = section_v.simulate(law, frame=args.frame, dt_s=args.dt)
    wall = time.perf_counter() - start
    print(section_v.format_report(run))
    steps = int(round(section_v.DURATION_S / args.dt))
    controller = pd_gravity.controller_from_config(pd_gravity.load_config(args.config))
    config = args.config or 'the installed quiet_standing.yaml'
    print(f'through the stimulation channels ({config}, the muscle model of the plant, '
          'replayed open loop on this trajectory):')
    for name, (peak, share) in replay_through_channels(controller, run).items():
        print(f'  {name:<22} peak demand {peak:6.1f} Nm, delivered {100.0 * share:5.1f} %')
    print(f'simulation: {steps} RK4 steps of {args.dt * 1e3:g} ms in {wall:.2f} s wall time '
          f'({section_v.DURATION_S / wall:.2f} x real time) on {describe_machine()}')
    if args.plot is not None:
        section_v.plot_figure3(run, args.plot)
        print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
