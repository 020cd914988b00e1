"""
The summary and figures of a recorded session (no rclpy: reads the MCAP).

Summary: phase timeline, knee end velocity (the knee angular velocity as SIT_DOWN is entered, as
paper 002 measures it), peak vertical hand force, peak delivered stimulation per channel. Figures
like paper 002's: knee angle against knee angular velocity with the switching curves (Figs. 4 and
7), knee angle and pulse width against time (Figs. 5 and 9).
"""

import dataclasses
import math
import pathlib
from typing import Dict, List, Mapping, Optional, Tuple

from fes_common.contract import DEFAULT_CHANNEL_MUSCLES, phase_name, PHASE_NAMES, SIDES
from fes_control.controllers.onoff import switching_line_deg_s
from fes_control.controllers.onzoff import switching_curve_deg_s, zone_bounds_deg_s
from fes_recording import bag_reader
import numpy as np


def _stamp_s(header: object) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


@dataclasses.dataclass
class SessionReport:
    """What a recorded session shows."""

    bag: str
    phases: List[Tuple[float, str, str]]            # (time s, phase, reason)
    joint_time_s: np.ndarray
    knee_rad: Dict[str, np.ndarray]                 # per side
    knee_velocity_rad_s: Dict[str, np.ndarray]
    stim_time_s: np.ndarray
    delivered_pulse_width_us: np.ndarray            # (samples, 8), after the envelope
    channel_muscles: List[str]
    hand_force_time_s: Dict[str, np.ndarray]
    hand_force_n: Dict[str, np.ndarray]             # vertical (z) force per side
    knee_end_velocity_deg_s: Dict[str, Optional[float]]
    metadata: Dict[str, Dict[str, str]]

    def phase_at(self, t_s: float) -> str:
        """Return the phase in force at ``t_s``."""
        current = PHASE_NAMES[0]
        for start, name, _ in self.phases:
            if start <= t_s:
                current = name
        return current

    def phase_start(self, name: str) -> Optional[float]:
        """Return when ``name`` was first entered, or None."""
        return next((t for t, phase, _ in self.phases if phase == name), None)


def _knee_end_velocity(time_s: np.ndarray, velocity: np.ndarray,
                       sit_down_s: Optional[float]) -> Optional[float]:
    """Knee velocity (deg/s) of the last sample at or before SIT_DOWN was entered."""
    if sit_down_s is None or time_s.size == 0:
        return None
    index = int(np.searchsorted(time_s, sit_down_s, side='right')) - 1
    return None if index < 0 else math.degrees(float(velocity[index]))


def analyse(bag: str) -> SessionReport:
    """Read a session recording and compute its summary."""
    phases: List[Tuple[float, str, str]] = []
    joints_t: List[float] = []
    knees: Dict[str, List[float]] = {side: [] for side in SIDES}
    knee_velocities: Dict[str, List[float]] = {side: [] for side in SIDES}
    stim_t: List[float] = []
    delivered: List[List[float]] = []
    hand_t: Dict[str, List[float]] = {side: [] for side in SIDES}
    hand_f: Dict[str, List[float]] = {side: [] for side in SIDES}
    topics = ['phase', 'joint_states', 'stim/state', 'handles/left', 'handles/right']
    wanted = {f'/{topic}' for topic in topics} | set(topics)
    for topic, _, msg in bag_reader.iter_decoded(bag):
        name = topic.lstrip('/')
        if topic not in wanted:
            continue
        if name == 'phase':
            label = phase_name(msg.phase)
            if not phases or phases[-1][1] != label:
                phases.append((_stamp_s(msg.header), label, msg.reason))
        elif name == 'joint_states':
            index = {joint: i for i, joint in enumerate(msg.name)}
            joints_t.append(_stamp_s(msg.header))
            for side in SIDES:
                i = index[f'knee_{side}']
                knees[side].append(msg.position[i])
                knee_velocities[side].append(msg.velocity[i] if msg.velocity else math.nan)
        elif name == 'stim/state':
            stim_t.append(_stamp_s(msg.header))
            delivered.append(list(msg.pulse_width_us))
        else:
            side = name.split('/')[1]
            hand_t[side].append(_stamp_s(msg.header))
            hand_f[side].append(msg.wrench.force.z)
    metadata = bag_reader.read_metadata(bag)
    report = SessionReport(
        bag=bag, phases=phases, joint_time_s=np.array(joints_t),
        knee_rad={s: np.array(v) for s, v in knees.items()},
        knee_velocity_rad_s={s: np.array(v) for s, v in knee_velocities.items()},
        stim_time_s=np.array(stim_t),
        delivered_pulse_width_us=np.array(delivered).reshape(-1, 8),
        channel_muscles=list(DEFAULT_CHANNEL_MUSCLES),
        hand_force_time_s={s: np.array(v) for s, v in hand_t.items()},
        hand_force_n={s: np.array(v) for s, v in hand_f.items()},
        knee_end_velocity_deg_s={}, metadata=metadata)
    sit_down_s = report.phase_start('SIT_DOWN')
    report.knee_end_velocity_deg_s = {
        side: _knee_end_velocity(report.joint_time_s, report.knee_velocity_rad_s[side],
                                 sit_down_s) for side in SIDES}
    return report


def format_summary(report: SessionReport) -> str:
    """Return the printed summary of a session."""
    lines = ['', 'Phase timeline (simulated time):']
    for index, (start, name, reason) in enumerate(report.phases):
        end = report.phases[index + 1][0] if index + 1 < len(report.phases) else None
        length = f'{end - start:6.2f} s' if end is not None else '   (end)'
        lines.append(f'  {start:7.2f} s  {name:12s} {length}   {reason}')
    lines.append('Knee end velocity (entering SIT_DOWN):')
    for side in SIDES:
        value = report.knee_end_velocity_deg_s[side]
        lines.append(f'  {side:5s}: ' + ('n/a' if value is None else f'{value:6.1f} deg/s'))
    lines.append('Peak vertical hand force:')
    for side in SIDES:
        force = report.hand_force_n[side]
        lines.append(f'  {side:5s}: ' + (f'{np.max(force):6.1f} N' if force.size else 'n/a'))
    lines.append('Peak delivered stimulation per channel (after the safety envelope):')
    peaks = (np.max(report.delivered_pulse_width_us, axis=0) if report.stim_time_s.size
             else np.zeros(8))
    for channel, (muscle, peak) in enumerate(zip(report.channel_muscles, peaks), start=1):
        lines.append(f'  channel {channel} {muscle:17s} {peak:6.1f} us')
    return '\n'.join(lines)


def _switching_curves(strategy: str, params: Mapping[str, object], side: str,
                      knee_deg: np.ndarray) -> List[Tuple[str, np.ndarray]]:
    """Return the labelled switching curves (deg/s) of the sit-down controller on one leg."""
    if strategy == 'onzoff':
        leg = {key.split('.')[-1]: float(value) for key, value in params.items()
               if key.startswith(f'onzoff.{side}.')}
        curve = np.array([switching_curve_deg_s(k, leg['max_velocity_deg_s'], leg['ox_low_deg'],
                                                leg['ox_high_deg']) for k in knee_deg])
        bounds = np.array([zone_bounds_deg_s(k, leg) for k in knee_deg])
        return [('switching curve', curve), ('ZONE lower bound', bounds[:, 0]),
                ('ZONE upper bound', bounds[:, 1])]
    if strategy == 'onoff':
        ox = float(params[f'onoff.{side}.ox_deg'])
        gradient = float(params[f'onoff.{side}.gradient_1_s'])
        return [('switching line', np.array([switching_line_deg_s(k, ox, gradient)
                                             for k in knee_deg]))]
    return []


def write_plots(report: SessionReport, directory: pathlib.Path, sit_down_strategy: str = '',
                controller_params: Optional[Mapping[str, object]] = None) -> List[pathlib.Path]:
    """Write the session's figures as PNG; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    directory.mkdir(parents=True, exist_ok=True)
    written: List[pathlib.Path] = []
    t = report.joint_time_s
    figure, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for side in SIDES:
        axes[0].plot(t, np.degrees(report.knee_rad[side]), label=f'knee {side}')
    axes[0].set_ylabel('knee angle (deg)')
    axes[0].legend()
    for channel, muscle in enumerate(report.channel_muscles):
        if muscle != 'none' and report.stim_time_s.size:
            axes[1].plot(report.stim_time_s, report.delivered_pulse_width_us[:, channel],
                         label=muscle)
    axes[1].set_ylabel('pulse width (us)')
    axes[1].set_xlabel('time (s)')
    axes[1].legend(fontsize='small', ncol=2)
    for start, name, _ in report.phases:
        for axis in axes:
            axis.axvline(start, color='grey', linewidth=0.5)
        axes[0].text(start, axes[0].get_ylim()[1], name, fontsize=7, rotation=90, va='top')
    figure.suptitle('Knee angle and delivered pulse width (cf. paper 002 Figs. 5 and 9)')
    path = directory / 'knee_and_pulse_width.png'
    figure.savefig(path, dpi=110)
    plt.close(figure)
    written.append(path)

    # Knee angle against knee angular velocity during sitting down, with the switching curves.
    start = report.phase_start('BUCKLE1')
    if start is not None:
        end = next((t for t, name, _ in report.phases if t > start and name == 'SITTING'),
                   float(t[-1]) if t.size else start)
        window = (t >= start) & (t <= end)
        figure, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
        grid = np.linspace(-10.0, 100.0, 221)
        for axis, side in zip(axes, SIDES):
            axis.plot(np.degrees(report.knee_rad[side][window]),
                      np.degrees(report.knee_velocity_rad_s[side][window]), label='trajectory')
            for label, curve in _switching_curves(sit_down_strategy, controller_params or {},
                                                  side, grid):
                axis.plot(grid, curve, '--', label=label)
            axis.set_title(f'{side} knee, {sit_down_strategy or "sit-down"}')
            axis.set_xlabel('knee angle (deg)')
            axis.axhline(0.0, color='grey', linewidth=0.5)
        axes[0].set_ylabel('knee angular velocity (deg/s)')
        axes[0].legend(fontsize='small')
        figure.suptitle('Sitting down in the knee state space (cf. paper 002 Figs. 4 and 7)')
        path = directory / 'knee_state_space.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(path)
    return written
