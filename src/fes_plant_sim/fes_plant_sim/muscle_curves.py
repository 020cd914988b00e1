"""
Command: plot the muscle model's curves for a profile (recruitment, torque-angle, -velocity).

Usage: ``python -m fes_plant_sim.muscle_curves [--profile NAME] [--out DIR]`` (default
docs/plant). Writes muscle_recruitment.png and muscle_torque_factors.png.
"""

import argparse
import pathlib
import sys
from typing import List, Optional

from fes_common.contract import MUSCLE_GROUPS, SIDES
from fes_plant_sim import muscles as mu
from fes_plant_sim.patient import load_named
import numpy as np


def draw(profile_name: str, directory: pathlib.Path) -> List[pathlib.Path]:
    """Draw the two figures into ``directory`` and return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    profile = load_named(profile_name)
    directory.mkdir(parents=True, exist_ok=True)
    pw = np.linspace(0.0, 500.0, 501)
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for name in (f'{group}_{SIDES[0]}' for group in MUSCLE_GROUPS):
        m = profile.muscles[name]
        for current, style in ((profile.reference_current_ma, '-'),
                               (0.7 * profile.reference_current_ma, '--')):
            r = mu.recruitment(pw, np.full_like(pw, current), m.threshold_pw_us,
                               m.saturation_pw_us, profile.reference_current_ma)
            ax.plot(pw, r, style, label=f'{name} {current:.0f} mA')
    ax.set_xlabel('pulse width (us)')
    ax.set_ylabel('recruited fraction')
    ax.set_title(f'Recruitment ({profile.name}): threshold to saturation')
    ax.legend(fontsize=7)
    ax.grid(True, linewidth=0.3)
    first = directory / 'muscle_recruitment.png'
    fig.savefig(first, dpi=110, bbox_inches='tight')
    plt.close(fig)

    fig, (left, right) = plt.subplots(1, 2, figsize=(9.0, 3.6))
    angle = np.linspace(-0.2, 2.2, 200)
    for group, optimal in mu.OPTIMAL_ANGLE_RAD.items():
        width = profile.muscles[f'{group}_left'].angle_width_rad
        left.plot(np.degrees(angle), mu.torque_angle(angle, optimal, width), label=group)
    left.set_xlabel('joint angle (deg, flexion +)')
    left.set_ylabel('torque-angle factor')
    left.legend(fontsize=8)
    left.grid(True, linewidth=0.3)
    v_max = profile.muscles[f'{MUSCLE_GROUPS[0]}_{SIDES[0]}'].max_velocity_rad_s
    velocity = np.linspace(-v_max, v_max, 200)
    right.plot(velocity, mu.torque_velocity(velocity, v_max))
    right.axvline(0.0, color='0.6', linewidth=0.5)
    right.set_xlabel('shortening velocity (rad/s; lengthening < 0)')
    right.set_ylabel('torque-velocity factor')
    right.grid(True, linewidth=0.3)
    fig.suptitle(f'Torque factors ({profile.name})')
    second = directory / 'muscle_torque_factors.png'
    fig.savefig(second, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return [first, second]


def main(argv: Optional[List[str]] = None) -> int:
    """Draw the figures."""
    parser = argparse.ArgumentParser(description='Plot the muscle model curves.')
    parser.add_argument('--profile', default='p3_paper000')
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('docs/plant'))
    args = parser.parse_args(argv)
    for path in draw(args.profile, args.out):
        print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
