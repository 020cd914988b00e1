"""``./fes bench NAME``: the project's benchmarks, each a module that prints its figures."""

import difflib
import runpy
import sys
from typing import Dict

# name -> (module run as __main__, what it measures)
BENCHMARKS: Dict[str, tuple] = {
    'plant': ('fes_plant_sim.bench',
              'real-time factors: plant, batch sit-down trial, plant node in lockstep'),
    'stim_latency': ('fes_stimulator.bench_latency',
                     'stimulator: command received -> bytes written at 100 Hz (p50/p99/max)'),
    'stim_codec': ('fes_stimulator.bench_codec',
                   'ScienceMode1/2 codec, emulator and envelope throughput'),
    'stim_sigkill': ('fes_stimulator.bench_sigkill',
                     "stimulator's subscribers SIGKILLed 50 times: device packet gaps, resets, "
                     'cuts'),
    'dds_stall': ('fes_stimulator.bench_dds_stall',
                  'publish() blocked after a subscriber is SIGKILLed, two bare rclpy processes'),
    'paper002_experiment': ('fes_bringup.experiment',
                            'paper 002 sit-down experiment: knee end velocity per controller'),
    'sensors_latency': ('fes_sensors.bench_latency',
                        'sensor node: frame received -> message published at 200 Hz'),
    'sensors_velocity': ('fes_sensors.velocity_report',
                         'velocity FIR response and error on a sit-down trajectory'),
    'recorder': ('fes_recording.bench_recorder', 'recorder throughput (msg/s with zero drops)'),
    'replay': ('fes_recording.bench_replay', 'offline replay speed (x real time)'),
    'loop-latency': ('fes_bringup.timing.bench_loop',
                     'closed loop in real time: sample read -> stimulation bytes, and a baseline'),
    'soak': ('fes_bringup.soak.run_soak',
             'whole graph in real time with injected faults (default 30 min)'),
    'quiet_standing': ('fes_bringup.quiet_standing',
                       'paper 003 section V run: figures and wall time'),
    'sweep_workers': ('fes_bringup.sweeps.bench_workers',
                      'batch trials in process, on local Ray with 1 and 2 workers: speed-up, '
                      'identical results'),
    'supervisor_loss': ('fes_control.bench_supervisor_loss',
                        'supervisor killed or stalled -> controller alarm and fallback command'),
    'supervisor_loss_wire': ('fes_bringup.supervisor_loss_wire',
                             'supervisor killed in each phase -> alarms, and what the emulated '
                             'device delivers'),
}


def listing() -> str:
    """Return the list of benchmarks with what each measures."""
    lines = ['benchmarks (./fes bench NAME [ARGS]):']
    lines += [f'  {name:20s} {what}' for name, (_, what) in sorted(BENCHMARKS.items())]
    return '\n'.join(lines)


def main() -> int:
    """Run the named benchmark with the remaining arguments, or list them."""
    if len(sys.argv) < 2:
        print(listing())
        return 0
    if sys.argv[1] not in BENCHMARKS:
        close = difflib.get_close_matches(sys.argv[1], BENCHMARKS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ''
        print(f"unknown benchmark '{sys.argv[1]}'{hint}\n{listing()}", file=sys.stderr)
        return 2
    module, _ = BENCHMARKS[sys.argv[1]]
    sys.argv = [module] + sys.argv[2:]
    runpy.run_module(module, run_name='__main__')
    return 0


if __name__ == '__main__':
    sys.exit(main())
