"""
How the controller follows the supervisor; plain Python, no ROS (docs/contracts.md).

Which phase applies to a sample, and what to do when the supervisor is lost.

Order. The supervisor publishes, for every joint_states sample it processes, the phase in force
after that sample (``phase/per_sample``, stamped with the sample's stamp). In lockstep the phase
decided on sample k applies from the first later sample on: before running a sample the
controller waits until the supervisor has answered the sample it ran before, then applies the
newest answer stamped before this sample. So the phase a sample runs in depends on the samples
alone, not on which message happened to arrive first. In real time nothing waits: each
transition on ``phase`` applies on arrival.

Loss. The supervisor asserts the liveliness of ``phase`` (DDS MANUAL_BY_TOPIC). In real time a
supervisor whose liveliness lapses is lost at once (within the lease). In lockstep a lapse alone
is only reported: the supervisor is lost when it also leaves a sample unanswered for the
controller's answer wait (0.5 s of wall time), since a supervisor that answers every sample is
working, however late a loaded machine runs its liveliness timer (a false loss would change the
run). The
reaction is that of a sensor fault in the same phase, the supervisor's plausibility checks being
gone with it:
- standing up, standing, or FAULT holding the standing pattern: hold the standing pattern
  open-loop for ``lost_hold_s``, then ramp every channel to zero over ``ramp_down_s`` (nobody
  is left to ask for a sit-down);
- sitting down, or FAULT ramping down: the open-loop ramp of every channel to zero;
- sitting, ESTOP, or a stimulator fault: zero; nothing new starts.
The supervisor is followed again as soon as it is alive and says anything but SITTING (a stalled
supervisor resuming: on an overloaded machine a healthy one can miss its lease, and its return
must cost no more than the hold); one that says SITTING has been restarted and does not know
the patient stands: it is followed once the reaction's output is zero (at once if it was zero,
else at the end of the ramp). ESTOP is followed at once.
"""

from collections import deque
from dataclasses import dataclass
from typing import Deque, Dict, Optional, Tuple

from fes_control.controllers.phases import ESTOP, FAULT, NAMES, SIT_DOWN_PHASES, SITTING
from fes_control.controllers.phases import STANDING_PHASES

# The newest per-sample answers kept: the lockstep graph runs the supervisor at most a few
# samples ahead of the controller.
VERDICT_HISTORY = 200

REACTION_HOLD = 'hold'
REACTION_RAMP_DOWN = 'ramp_down'
REACTION_ZERO = 'zero'


@dataclass
class Verdict:
    """The supervisor's phase after one sample (``phase/per_sample``)."""

    stamp_ns: int
    phase: int
    previous_phase: int
    index: int = 0                   # how many answers had come before this one
    trusted: bool = True             # False: refused (several publishers), the phase kept


@dataclass
class Loss:
    """The reaction to a lost supervisor, from the phase it was lost in."""

    reaction: str
    since_s: float
    interrupted: int                 # the phase whose fallback runs (the one FAULT interrupted)
    ramp_since_s: Optional[float] = None
    heard: bool = False              # a phase has come from the supervisor since
    answers_before: int = 0          # answers (phase/per_sample) received before the loss
    phase: int = SITTING             # the supervisor's phase when it was lost


def interrupted_phase(phase: int, previous_phase: int) -> int:
    """Return the phase a loss interrupts: in FAULT, the phase the fault interrupted."""
    return previous_phase if phase == FAULT else phase


def loss_reaction(interrupted: int) -> str:
    """Return the reaction to losing the supervisor while in phase ``interrupted``."""
    if interrupted in STANDING_PHASES:
        return REACTION_HOLD
    if interrupted in SIT_DOWN_PHASES or interrupted == FAULT:
        return REACTION_RAMP_DOWN
    return REACTION_ZERO


class PhaseFollower:
    """The phase the controller runs, from ``phase``, ``phase/per_sample`` and liveliness."""

    def __init__(self, lockstep: bool, lost_hold_s: float, ramp_down_s: float) -> None:
        self.lockstep = lockstep
        self.lost_hold_s = lost_hold_s
        self.ramp_down_s = ramp_down_s
        self.phase = SITTING            # the supervisor's phase, as it applies to the samples
        self.previous_phase = SITTING
        self.verdicts: Deque[Verdict] = deque(maxlen=VERDICT_HISTORY)
        self.newest_verdict_ns: Optional[int] = None
        self.last_sample_ns: Optional[int] = None
        self.alive = False
        self.seen_alive = False
        self.loss: Optional[Loss] = None
        self.last_loss = ''
        self.counters: Dict[str, int] = dict.fromkeys(
            ('supervisor_losses', 'supervisor_returns', 'liveliness_lapses',
             'unanswered_samples', 'verdicts', 'verdicts_out_of_order', 'phases_refused'), 0)

    # -- inputs ----------------------------------------------------------------------------
    def _refused(self, phase: int, previous_phase: int, sole: bool) -> bool:
        """
        Return True if a phase from one of several publishers must not be followed.

        With more than one publisher nobody can tell the supervisor from the other; only FAULT
        and ESTOP, which never raise the stimulation, are followed then (the rest is counted).
        """
        if sole or phase in (FAULT, ESTOP):
            return False
        self.counters['phases_refused'] += 1
        return True

    def on_phase(self, phase: int, previous_phase: int, sole: bool = True) -> None:
        """
        Take a transition from ``phase`` (in lockstep only until the first per-sample one).

        ``sole``: it comes from the only publisher of ``phase``.
        """
        if self._refused(phase, previous_phase, sole):
            return
        if self.loss is not None and not self.lockstep and not self.alive:
            # Heard while no supervisor is seen alive: the lost one's, taken late (a loaded
            # executor), or a new one's before its liveliness: a return is judged on what comes
            # once one is alive (its answers keep coming).
            return
        if not self.lockstep or self.newest_verdict_ns is None:
            self.phase, self.previous_phase = phase, previous_phase
            if self.loss is not None:
                self.loss.heard = True

    def on_verdict(self, stamp_ns: int, phase: int, previous_phase: int,
                   sole: bool = True) -> None:
        """Take the supervisor's phase after the sample stamped ``stamp_ns``."""
        if self.newest_verdict_ns is not None and stamp_ns < self.newest_verdict_ns:
            self.counters['verdicts_out_of_order'] += 1
            return
        if self._refused(phase, previous_phase, sole):
            # The sample counts as answered (lockstep goes on); its phase is not followed.
            last = self.verdicts[-1] if self.verdicts else Verdict(0, self.phase,
                                                                   self.previous_phase)
            phase, previous_phase = last.phase, last.previous_phase
            refused = True
        else:
            refused = False
        if not refused and self.loss is not None and not self.lockstep and self.alive \
                and stamp_ns >= self.loss.since_s * 1e9:
            # Real time follows `phase`; after a loss the answers say what the returned
            # supervisor's phase is (a stalled one publishes no transition on its return). Only
            # an answer taken while a supervisor is alive, to a sample stamped after the loss:
            # the lost supervisor's last answers, queued and taken late by a loaded executor,
            # said STANDING and brought back the standing controller before a restarted one's
            # SITTING, which then cut the held pattern to zero (seen on the wire:
            # fes_bringup/test/test_supervisor_lost_wire.py).
            self.phase, self.previous_phase = phase, previous_phase
            self.loss.heard = True
        self.verdicts.append(Verdict(stamp_ns, phase, previous_phase, self.counters['verdicts'],
                                     not refused))
        self.counters['verdicts'] += 1
        self.newest_verdict_ns = stamp_ns

    def on_liveliness(self, t_s: float, alive: bool) -> None:
        """Take a liveliness change of the supervisor's ``phase`` publisher."""
        if alive:
            if self.loss is not None and not self.alive:
                self.counters['supervisor_returns'] += 1
            self.alive = self.seen_alive = True
            return
        if self.alive:
            self.counters['liveliness_lapses'] += 1
        self.alive = False
        if not self.lockstep:
            self._lose(t_s)

    def unanswered(self, t_s: float) -> bool:
        """
        Take a lockstep sample left unanswered too long; return True if the supervisor is lost.

        Lost if its liveliness has lapsed too; otherwise the sample runs in the phase known.
        """
        self.counters['unanswered_samples'] += 1
        if not self.alive:
            self._lose(t_s)
        return self.loss is not None

    def _lose(self, t_s: float) -> None:
        if self.loss is not None or not self.seen_alive:
            return
        interrupted = interrupted_phase(self.phase, self.previous_phase)
        self.loss = Loss(loss_reaction(interrupted), t_s, interrupted,
                         answers_before=self.counters['verdicts'], phase=self.phase)
        self.counters['supervisor_losses'] += 1
        self.last_loss = f'supervisor lost in {NAMES.get(self.phase, self.phase)}: ' \
            f'{self.loss.reaction.replace("_", " ")}'

    def label(self) -> int:
        """
        Return the phase a command names: the phase in force, or while lost the one lost in.

        The stimulator checks it against the phase it heard: the reaction to a loss keeps the
        lost supervisor's phase even once a restarted one has been heard (SITTING), until the
        reaction ends, so the stimulator, which follows that SITTING only once the output is
        zero (or not yet at all), does not refuse the hold and cut it short with its own
        silence reaction (seen on the wire).
        """
        return self.loss.phase if self.loss is not None else self.phase

    # -- sequencing ------------------------------------------------------------------------
    def ready(self) -> bool:
        """Return False while a lockstep sample must wait for the supervisor's answer."""
        if not self.lockstep or not self.seen_alive or self.loss is not None:
            return True
        if self.last_sample_ns is None:
            return True
        newest = self.newest_verdict_ns
        return newest is not None and newest >= self.last_sample_ns

    def for_sample(self, stamp_ns: int, t_s: float) -> Tuple[int, int]:
        """Return the (phase, previous) the controller runs the sample stamped ``stamp_ns`` in."""
        self.last_sample_ns = stamp_ns
        if self.lockstep:
            while self.verdicts and self.verdicts[0].stamp_ns < stamp_ns:
                verdict = self.verdicts.popleft()
                self.phase, self.previous_phase = verdict.phase, verdict.previous_phase
                if self.loss is not None and verdict.trusted \
                        and verdict.index >= self.loss.answers_before:
                    self.loss.heard = True
        return self.effective(t_s)

    def effective(self, t_s: float) -> Tuple[int, int]:
        """Return the (phase, previous) the switch runs at ``t_s``, loss reaction included."""
        loss = self.loss
        if loss is None:
            return self.phase, self.previous_phase
        if loss.reaction == REACTION_HOLD and t_s - loss.since_s >= self.lost_hold_s:
            loss.reaction, loss.ramp_since_s = REACTION_RAMP_DOWN, t_s
        if loss.reaction == REACTION_RAMP_DOWN and loss.ramp_since_s is None:
            loss.ramp_since_s = t_s
        if self.alive and loss.heard and self._may_follow_again(loss, t_s):
            self.loss = None
            return self.phase, self.previous_phase
        if loss.reaction == REACTION_HOLD:
            return FAULT, loss.interrupted
        if loss.reaction == REACTION_RAMP_DOWN:
            return FAULT, FAULT
        return SITTING, SITTING

    def _may_follow_again(self, loss: Loss, t_s: float) -> bool:
        if loss.reaction == REACTION_ZERO or self.phase != SITTING:
            return True
        return (loss.reaction == REACTION_RAMP_DOWN and loss.ramp_since_s is not None
                and t_s - loss.ramp_since_s >= self.ramp_down_s)
