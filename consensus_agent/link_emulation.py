"""
Seeded message loss and delay, injected in an agent's receive path.

Real networks drop and delay; ``tc netem`` is not available everywhere, so an
agent can emulate a lossy, slow link itself: every received broadcast is
offered to a :class:`LinkEmulator`, which drops it with probability
``drop_probability`` (always, for a peer in ``silent_peers``) and otherwise
holds it back for ``delay_s`` plus a uniform ``jitter_s``.  :meth:`due`
releases what has waited long enough, in arrival-time order.  Same seed,
same offers: same result.
"""

from dataclasses import dataclass, field
import heapq
import random
from typing import Any, FrozenSet, List, Tuple


@dataclass(frozen=True)
class LinkEmulation:
    """How bad the emulated link is."""

    drop_probability: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    silent_peers: FrozenSet[int] = frozenset()
    seed: int = 0

    def __post_init__(self):
        """Check the ranges."""
        if not 0.0 <= self.drop_probability <= 1.0:
            raise ValueError(f'drop_probability must be in [0, 1], got {self.drop_probability}')
        if self.delay_s < 0.0 or self.jitter_s < 0.0:
            raise ValueError('delay_s and jitter_s must be >= 0')

    @property
    def active(self) -> bool:
        """Return True when the emulation changes anything."""
        return bool(self.drop_probability or self.delay_s or self.jitter_s
                    or self.silent_peers)


@dataclass
class LinkEmulator:
    """Drops and delays offered messages as its :class:`LinkEmulation` says."""

    emulation: LinkEmulation
    offered: int = 0
    dropped: int = 0
    _queue: List[Tuple[float, int, Any]] = field(default_factory=list)
    _rng: random.Random = field(init=False)

    def __post_init__(self):
        """Seed the random source."""
        self._rng = random.Random(self.emulation.seed)

    def offer(self, peer: int, payload: Any, now: float) -> bool:
        """Offer a message received at ``now``; return False if it is dropped."""
        e = self.emulation
        self.offered += 1
        if peer in e.silent_peers or (e.drop_probability and
                                      self._rng.random() < e.drop_probability):
            self.dropped += 1
            return False
        delay = e.delay_s + (self._rng.uniform(0.0, e.jitter_s) if e.jitter_s else 0.0)
        heapq.heappush(self._queue, (now + delay, self.offered, payload))
        return True

    def due(self, now: float) -> List[Any]:
        """Return the held messages whose delay has passed at ``now``."""
        out = []
        while self._queue and self._queue[0][0] <= now:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def clear(self) -> None:
        """Forget every held message."""
        self._queue.clear()

    def __len__(self) -> int:
        """Return the number of messages held back."""
        return len(self._queue)
