"""
``python -m fes_recording.replay``: replay a recorded session through a controller, offline.

Runs the session's joint_states (with its recorded phase) through any controller built by a
factory ``module:callable`` from a flat parameter mapping, writes a new MCAP with the recomputed
commands on stim/command (the recorded ones under /recorded/...), and prints the per-channel
differences against the recorded commands. Without options it replays with the recorded
controller and parameters (the session's ``controller`` metadata, else the recorded parameters
of the controller node with the stack's phase switch); exit code 0 if the recomputed commands
are identical to the recorded ones, 1 if they differ, 2 on bad input.
"""

import argparse
import contextlib
import dataclasses
import gc
import importlib
import pathlib
import sys
import time
from typing import Callable, Dict, List, Mapping, Optional, Tuple

from fes_common.parameter_files import load_yaml, node_parameters
from fes_recording.bag_reader import BagError
from fes_recording.replay import open_loop
from fes_recording.replay.output_bag import write_replay_bag

# The stack's own controller: the phase switch the controller node runs.
DEFAULT_FACTORY = 'fes_control.controllers.switch:phase_switch'
CONTROLLER_NODE = 'controller'


def load_factory(spec: str) -> Callable[[Mapping[str, object]], object]:
    """Import ``module:callable``."""
    module_name, _, attribute = spec.partition(':')
    if not module_name or not attribute:
        raise ValueError(f"controller factory '{spec}' is not of the form module:callable")
    return getattr(importlib.import_module(module_name), attribute)


def recorded_controller(metadata: Mapping[str, Mapping[str, str]],
                        node_name: str = CONTROLLER_NODE) -> Tuple[str, Dict[str, object]]:
    """
    Return (factory, parameters) recorded with a session.

    The ``controller`` metadata record (written by the recorder from its controller_factory and
    controller_params_file parameters) wins; else the parameters the recorder fetched from the
    node named ``node_name``, with the default factory.
    """
    record = metadata.get('controller')
    if record and record.get('factory'):
        return record['factory'], node_parameters(record.get('parameters_yaml', ''), node_name)
    parameters = recorded_node_parameters(metadata, node_name)
    if parameters:
        return DEFAULT_FACTORY, parameters
    raise LookupError('the recording names no controller (no "controller" metadata and no '
                      f'parameters of a node "{node_name}"): pass --controller and --params')


@dataclasses.dataclass
class ReplayOutcome:
    """What one replay did."""

    factory: str
    comparison: open_loop.Comparison
    commands: int
    session_s: float            # recorded time span of the samples stepped
    wall_s: float               # wall time of the controller steps
    closed_loop: Optional[str] = None   # the closed-loop outcome table, if asked for


def load_patient(spec: str, metadata: Mapping[str, Mapping[str, str]]) -> Tuple[str, object]:
    """
    Return (label, patient profile) for a closed-loop replay.

    ``spec`` is 'recorded' (the profile recorded with the session: the recorder's ``patient``
    metadata, else the ``profile`` parameter recorded from the plant node), a YAML file, or the
    name of a profile in config/patients.
    """
    from fes_plant_sim import patient
    if spec == 'recorded':
        record = metadata.get('patient')
        if record and record.get('profile_yaml'):
            return (record.get('file') or 'the recorded patient',
                    patient.profile_from_dict(load_yaml(record['profile_yaml'])))
        spec = str(recorded_node_parameters(metadata, 'plant').get('profile', ''))
        if not spec:
            raise LookupError('the recording has no patient profile: pass --closed-loop NAME')
    return spec, patient.load_named(spec)


def recorded_node_parameters(metadata: Mapping[str, Mapping[str, str]],
                             node_name: str) -> Dict[str, object]:
    """Return the parameters recorded from the node named ``node_name`` ({} if none)."""
    for name, data in metadata.items():
        if name.startswith('parameters:') and name.rsplit('/', 1)[-1] == node_name:
            return node_parameters(data['parameters_yaml'], data['node'])
    return {}


@contextlib.contextmanager
def _without_cycle_collection():
    """
    Hold Python's cycle collector off while a replay runs (reference counting still frees).

    A replay builds tens of thousands of small objects (samples, their dicts, commands) that
    hold no reference cycles; the collector's passes over them cost a fifth of a replay of the
    main job and free nothing.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def run_replay(bag: str, output: Optional[str] = None, factory: Optional[str] = None,
               parameter_files: Optional[List[str]] = None, node_name: str = CONTROLLER_NODE,
               namespace: str = '', all_samples: bool = False,
               closed_loop_patient: Optional[str] = None) -> ReplayOutcome:
    """
    Replay ``bag``; write ``output`` if given; return the comparison and timings.

    With ``closed_loop_patient`` (see load_patient), the recorded session's requests are also
    re-enacted with these parameters on that simulated patient (the stack's controllers only).
    """
    with _without_cycle_collection():
        session = open_loop.load_session(bag, namespace)
    parameters: Dict[str, object] = {}
    if parameter_files:
        for path in parameter_files:
            parameters.update(node_parameters(pathlib.Path(path).read_text(), node_name))
    if factory is None or not parameter_files:
        try:
            recorded_factory, recorded_parameters = recorded_controller(session.metadata,
                                                                        node_name)
        except LookupError:
            if factory is None and not parameter_files:
                raise
            recorded_factory, recorded_parameters = DEFAULT_FACTORY, {}
        factory = factory or recorded_factory
        parameters = parameters or recorded_parameters
    controller = load_factory(factory)(parameters)
    with _without_cycle_collection():
        start = time.perf_counter()
        recomputed = open_loop.replay(session, controller, all_samples)
        wall_s = time.perf_counter() - start
        comparison = open_loop.compare(session.commands, recomputed,
                                       [s.stamp_ns for s in session.samples])
    if output:
        summary = {'source': bag, 'factory': factory, 'parameter_files': ','.join(
            parameter_files or []), 'identical': str(comparison.identical).lower(),
            'matched': str(comparison.matched)}
        write_replay_bag(bag, output, open_loop.topic_names(namespace)['stim/command'],
                         recomputed, {'replay': summary})
    stamps = [c.stamp_ns for c in recomputed]
    span = (max(stamps) - min(stamps)) * 1e-9 if len(stamps) > 1 else 0.0
    table = None
    if closed_loop_patient is not None:
        from fes_recording.replay import closed_loop
        label, profile = load_patient(closed_loop_patient, session.metadata)
        supervisor = recorded_node_parameters(session.metadata, 'supervisor')
        for path in parameter_files or []:
            supervisor.update(node_parameters(pathlib.Path(path).read_text(), 'supervisor'))
        simulated = closed_loop.simulate(session, parameters, supervisor, profile)
        table = closed_loop.format_outcomes(closed_loop.recorded_outcome(session), simulated,
                                            label)
    return ReplayOutcome(factory, comparison, len(recomputed), span, wall_s, table)


def main(argv: Optional[List[str]] = None) -> int:
    """Parse the command line, replay, print the differences."""
    parser = argparse.ArgumentParser(prog='python -m fes_recording.replay', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='recorded session (.mcap; recover a killed one first)')
    parser.add_argument('--controller', help='factory module:callable (default: recorded)')
    parser.add_argument('--params', action='append', help='ros__parameters YAML (repeatable)')
    parser.add_argument('--node-name', default=CONTROLLER_NODE,
                        help='node whose parameters apply (default: controller)')
    parser.add_argument('--namespace', default='', help='namespace of the recorded graph')
    parser.add_argument('--output', help='MCAP to write with the recomputed commands')
    parser.add_argument('--all-samples', action='store_true',
                        help='step every joint_states sample, not only the answered ones')
    parser.add_argument('--closed-loop', nargs='?', const='recorded', metavar='PATIENT',
                        help='also re-enact the session on a simulated patient: "recorded" '
                        '(default), a profile YAML or a config/patients name')
    args = parser.parse_args(argv)
    try:
        outcome = run_replay(args.bag, args.output, args.controller, args.params,
                             args.node_name, args.namespace, args.all_samples,
                             args.closed_loop)
    except (BagError, OSError, LookupError, ValueError, ImportError) as error:
        print(f'replay: {error}', file=sys.stderr)
        return 2
    print(f'{args.bag}: {outcome.commands} commands from {outcome.factory}')
    print(open_loop.format_comparison(outcome.comparison))
    if outcome.wall_s > 0.0:
        print(f'replay speed: {outcome.session_s / outcome.wall_s:.1f} x real time')
    if outcome.closed_loop:
        print(outcome.closed_loop)
    if args.output:
        print(f'wrote {args.output}')
    return 0 if outcome.comparison.identical else 1
