"""
The Foxglove layout of a session, as paper 002's figures show one.

Built from the live view's channels;
``python -m fes_bringup.foxglove_layout docs/foxglove/session_layout.json`` writes it (a test
checks the file in the repository is this layout). In Foxglove: Layouts, Import from file.

* knee angle and the pulse width of every stimulated muscle against time (paper 002, Figs. 5
  and 9), with the phase as a state band;
* knee angle against knee angular velocity, each leg (the state space of Figs. 4 and 7, where
  On/Off and ONZOFF switch);
* the patient model in 3D, posed by the joint transforms, and the handle forces.
"""

import sys
from typing import List, Optional

from fes_bringup import patient_scene
from fes_common.contract import MUSCLES, SIDES
import foxglove.layouts as fl

JOINTS_TOPIC = '/live/joints'
STIMULATION_TOPIC = '/live/stimulation'
PHASE_TOPIC = '/live/phase'
HAND_FORCES_TOPIC = '/live/hand_forces'
DESCRIPTION_TOPIC = '/robot_description'


def _plot(title: str, series: List[fl.PlotSeries], y_label: str, **config: object) -> fl.Panel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=series, y_axis_label=y_label, show_legend=True, legend_display='top', **config))


def knee_and_pulse_width() -> fl.SplitContainer:
    """Return knee angle, pulse widths and phase against time (paper 002, Figs. 5 and 9)."""
    knees = _plot('Knee angle', [
        fl.PlotSeries(value=f'{JOINTS_TOPIC}.knee_{side}_deg', label=f'knee {side} (deg)')
        for side in SIDES], 'deg (flexion +)')
    widths = _plot('Delivered pulse width', [
        fl.PlotSeries(value=f'{STIMULATION_TOPIC}.{muscle}_us', label=muscle.replace('_', ' '))
        for muscle in MUSCLES], 'us')
    phase = fl.StateTransitionsPanel(title='Phase', config=fl.StateTransitionsConfig(paths=[
        fl.StateTransitionsSeries(value=f'{PHASE_TOPIC}.name', label='phase')]))
    return fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=2, content=knees), fl.SplitItem(proportion=2, content=widths),
        fl.SplitItem(proportion=1, content=phase)])


def knee_state_space() -> fl.SplitContainer:
    """Return knee angular velocity against knee angle per leg (paper 002, Figs. 4 and 7)."""
    return fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=_plot(
            f'Knee {side}: velocity against angle',
            [fl.PlotSeries(value=f'{JOINTS_TOPIC}.knee_{side}_velocity_deg_s',
                           x_value_path=f'{JOINTS_TOPIC}.knee_{side}_deg',
                           label=f'knee {side}')],
            'deg/s', x_axis_val='custom', x_axis_label='knee angle (deg)',
            x_axis_path=fl.PlotXAxisPath(value=f'{JOINTS_TOPIC}.knee_{side}_deg')))
        for side in SIDES])


def patient_and_hands() -> fl.SplitContainer:
    """Return the patient model in 3D and the handle forces."""
    model = fl.ThreeDeePanel(title='Patient model', config=fl.ThreeDeeConfig(
        fixed_frame=patient_scene.WORLD_FRAME, follow_tf=patient_scene.WORLD_FRAME,
        layers={'patient': fl.BaseRendererUrdfLayerSettings(
            label='patient (plant URDF)', source_type='topic', topic=DESCRIPTION_TOPIC,
            control_mode='transforms', display_mode='visual')}))
    forces = _plot('Handle forces', [
        fl.PlotSeries(value=f'{HAND_FORCES_TOPIC}.{side}.{axis}', label=f'{side} {axis} (N)')
        for side in SIDES for axis in 'xyz'], 'N')
    return fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=3, content=model), fl.SplitItem(proportion=2, content=forces)])


def session_layout() -> fl.Layout:
    """Return the whole layout: time series, state space, patient and hands side by side."""
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=3, content=knee_and_pulse_width()),
        fl.SplitItem(proportion=2, content=knee_state_space()),
        fl.SplitItem(proportion=2, content=patient_and_hands())]))


def layout_json() -> str:
    """Return the layout as the JSON text of the file in the repository."""
    import json
    return json.dumps(json.loads(session_layout().to_json()), indent=2, sort_keys=True) + '\n'


def main(argv: Optional[List[str]] = None) -> int:
    """Write the layout to the file given (or print it)."""
    args = sys.argv[1:] if argv is None else argv
    if args:
        with open(args[0], 'w') as out:
            out.write(layout_json())
    else:
        sys.stdout.write(layout_json())
    return 0


if __name__ == '__main__':
    sys.exit(main())
