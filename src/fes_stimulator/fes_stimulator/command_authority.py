"""
Who may command the stimulator: the configured controller and supervisor, alone, and alive.

Plain Python. The rmw here gives no publisher GID in a message's info (rclpy's MessageInfo has
timestamps and sequence numbers only), so no message can be traced to its publisher. What can
be known is the graph: the publishers of ``stim/command`` and ``phase``, with their node names
and endpoint GIDs, and the publishers each subscription has matched. ``PublisherWatch`` keeps
that per topic and says whether the configured node publishes alone (docs/contracts.md,
"Command authority"):

- ``sole``: one publisher, of the configured node; nothing to say;
- ``absent``: none (or none the subscription matched yet): commands are refused, no alarm;
- ``contested``: another publisher too (another node, a second endpoint with the configured
  node's name, one whose name the graph does not know yet, or more matched than the graph
  shows): the reaction of ``Authority`` below, and an alarm (for a publisher without a known
  name only after a grace, the time the rmw takes to learn names).

``Authority`` joins the two watches and the supervisor's liveliness into what the core does:
whether the output may rise (not while either topic is contested, nor while the supervisor
is not seen alive in a live session), whether to latch FAULT (the ``fault`` reaction), and the
alarm text for /diagnostics and stim/state.
"""

from dataclasses import dataclass, field
from typing import List, Optional, Sequence

REACTIONS = ('refuse', 'fault')
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'   # the graph's node name before the rmw learns it
NAME_GRACE_S = 1.0      # a publisher without a known node name is tolerated this long
# A topic stays contested this long after its other publisher left the graph: the subscription
# may still hold the departed one's last commands, and any of them taken once the graph shows
# the configured node alone would be obeyed. Far above the commands' staleness bound (0.1 s),
# after which such a command is refused as stale anyway.
CONTEST_DRAIN_S = 1.0


@dataclass(frozen=True)
class Endpoint:
    """A publisher in the graph: its node's fully qualified name and its endpoint GID."""

    node: str
    gid: str


def _unknown(endpoint: Endpoint) -> bool:
    # Qualified, it reads '_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_'.
    return endpoint.node.endswith(UNKNOWN_NODE)


def fully_qualified(name: str, namespace: str) -> str:
    """Return ``name`` resolved in ``namespace`` ('/ns/name'); an absolute name is kept."""
    if name.startswith('/'):
        return name
    return f"{namespace.rstrip('/')}/{name}"


@dataclass
class PublisherWatch:
    """The publishers of one topic, judged against the node allowed to publish it."""

    topic: str
    allowed_node: str
    endpoints: List[Endpoint] = field(default_factory=list)
    matched: int = 0
    foreign_seen: int = 0                  # distinct foreign endpoints seen since start
    _unknown_since_s: Optional[float] = None
    _contested_s: Optional[float] = None   # the last update that found another publisher
    _updated_s: float = 0.0
    _foreign_gids: set = field(default_factory=set)

    def update(self, now_s: float, endpoints: Sequence[Endpoint], matched: int) -> None:
        """Take the graph's publishers of the topic and the subscription's matched count."""
        self.endpoints = list(endpoints)
        self.matched = matched
        self._updated_s = now_s
        if any(_unknown(e) for e in self.endpoints):
            if self._unknown_since_s is None:
                self._unknown_since_s = now_s
        else:
            self._unknown_since_s = None
        if self.others() or self._hidden():
            self._contested_s = now_s
        for endpoint in self.foreign():
            if endpoint.gid not in self._foreign_gids:
                self._foreign_gids.add(endpoint.gid)
                self.foreign_seen += 1

    def _unknown_tolerated(self) -> bool:
        return (self._unknown_since_s is not None and
                self._updated_s - self._unknown_since_s < NAME_GRACE_S)

    def others(self) -> List[Endpoint]:
        """Return the publishers that are not the allowed one (a second of its name included)."""
        allowed = [e for e in self.endpoints if e.node == self.allowed_node]
        return [e for e in self.endpoints if e.node != self.allowed_node] + allowed[1:]

    def foreign(self) -> List[Endpoint]:
        """Return the other publishers, but not one whose name the rmw may still be learning."""
        tolerated = self._unknown_tolerated()
        return [e for e in self.others() if not (tolerated and _unknown(e))]

    def sole(self) -> bool:
        """Whether the allowed node is the one publisher, and the subscription matched only it."""
        return (len(self.endpoints) == 1 and self.endpoints[0].node == self.allowed_node
                and self.matched == 1)

    def _hidden(self) -> bool:
        return self.matched > max(1, len(self.endpoints))

    def contested(self) -> bool:
        """
        Whether a publisher other than the allowed one is (or may be) in the graph.

        Or was, less than CONTEST_DRAIN_S ago: its commands may still be queued.
        """
        return (self._contested_s is not None and
                self._updated_s - self._contested_s < CONTEST_DRAIN_S)

    def describe(self) -> str:
        """Return the alarm text: '' unless a foreign publisher is known (past the name grace)."""
        foreign = self.foreign()
        if not foreign and not self._hidden():
            return ''
        names = ', '.join(sorted({e.node for e in foreign})) or 'one the graph does not show'
        return (f'{max(len(self.endpoints), self.matched)} publishers of {self.topic} '
                f'(allowed: {self.allowed_node} alone); foreign: {names}')


@dataclass(frozen=True)
class AuthorityConfig:
    """Who may command, and what a contested topic does."""

    controller_node: str
    supervisor_node: str
    reaction: str = 'refuse'
    lockstep: bool = False        # a lapse of the supervisor's liveliness is then only reported

    def __post_init__(self) -> None:
        """Check the reaction."""
        if self.reaction not in REACTIONS:
            raise ValueError(f"reaction '{self.reaction}' is not one of {list(REACTIONS)}")


class Authority:
    """The graph's verdict on the command and phase publishers, and the supervisor's liveliness."""

    def __init__(self, config: AuthorityConfig) -> None:
        self.config = config
        self.commands = PublisherWatch('stim/command', config.controller_node)
        self.phases = PublisherWatch('phase', config.supervisor_node)
        self.supervisor_alive = False
        self.supervisor_seen_alive = False
        self.liveliness_lapses = 0
        # Live: the supervisor's liveliness lapsed since the phase in force was followed (the
        # core then defers a SITTING, see StimulatorCore.set_phase).
        self.lost_since_phase = False

    def on_liveliness(self, alive_count: int) -> None:
        """Take a liveliness change of the phase publishers (DDS, wall clock)."""
        alive = alive_count > 0
        if self.supervisor_alive and not alive:
            self.liveliness_lapses += 1
            self.lost_since_phase = not self.config.lockstep
        self.supervisor_alive = alive
        self.supervisor_seen_alive |= alive

    def on_supervisor_phase(self) -> None:
        """
        Take a phase followed from the supervisor alone (no other publisher of ``phase``).

        In lockstep, where a lapse of the liveliness is only reported, that phase shows that the
        supervisor exists, as its first liveliness event would: Fast DDS at times sends no such
        event to a reader that matched at start-up (seen once in 43 session starts), and the
        simulated patient was then never stimulated. Live, only DDS's liveliness counts, since
        only a writer it counts alive can be seen to lapse.
        """
        if self.config.lockstep and not self.phases.contested():
            self.supervisor_seen_alive = True

    def contested(self) -> bool:
        """Whether either topic has a publisher besides the allowed one."""
        return self.commands.contested() or self.phases.contested()

    def supervisor_lost(self) -> bool:
        """Whether the supervisor's liveliness is not seen and that restricts the output."""
        if not self.supervisor_seen_alive:
            return True
        return not self.supervisor_alive and not self.config.lockstep

    def may_rise(self) -> bool:
        """Whether the output may rise above what it is (no contest, a live supervisor)."""
        return not self.contested() and not self.supervisor_lost()

    def latch_fault(self) -> str:
        """Return the fault to latch under the ``fault`` reaction, or ''."""
        if self.config.reaction != 'fault':
            return ''
        alarm = self.commands.describe() or self.phases.describe()
        return f'command authority: {alarm}' if alarm else ''

    def phase_allowed(self, phase: int, lowering_phases: Sequence[int]) -> bool:
        """Whether a phase message is followed: always ESTOP/FAULT, others unless contested."""
        return phase in lowering_phases or not self.phases.contested()

    def alarm(self) -> str:
        """Return the alarm text ('' if none): a contested topic or a lost supervisor."""
        texts = [t for t in (self.commands.describe(), self.phases.describe()) if t]
        if self.supervisor_seen_alive and not self.supervisor_alive:
            texts.append('supervisor liveliness lost' +
                         (' (lockstep: reported only)' if self.config.lockstep else
                          ': output may not rise'))
        return '; '.join(texts)
