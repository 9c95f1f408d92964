"""
The consensus input with delays: zero-order-hold histories (paper eq. 3).

u_ix = mean_j ( x_j(kT - tau_j) - x_i(kT - tau_i) ), likewise u_iy, over the
neighbours j that agent i currently hears.  A delayed value is the newest
sample whose stamp is no newer than kT - tau.
"""

import bisect
from typing import Generic, List, Optional, Sequence, Tuple, TypeVar

#: Stamps closer than this (seconds) count as equal: sim stamps are k * T.
STAMP_TOLERANCE = 1e-6

T = TypeVar('T')


class DelayedHistory(Generic[T]):
    """
    Timestamped samples of one signal, read back with a delay (ZOH).

    ``max_age`` bounds memory: samples older than ``newest - max_age`` are
    dropped, except the newest of them, which a zero-order hold still needs.
    """

    def __init__(self, max_age: float):
        """Keep samples for ``max_age`` seconds behind the newest one."""
        if not max_age > 0.0:
            raise ValueError(f'max_age must be > 0 s, got {max_age!r}')
        self._max_age = float(max_age)
        self._stamps: List[float] = []
        self._values: List[T] = []

    def __len__(self) -> int:
        """Return the number of samples held."""
        return len(self._stamps)

    def clear(self) -> None:
        """Forget every sample (e.g. after a clock jump)."""
        self._stamps.clear()
        self._values.clear()

    @property
    def newest_stamp(self) -> Optional[float]:
        """Stamp of the newest sample, or None when empty."""
        return self._stamps[-1] if self._stamps else None

    def add(self, stamp: float, value: T) -> None:
        """Insert a sample; a sample with an existing stamp replaces it."""
        stamp = float(stamp)
        if self._stamps and stamp > self._stamps[-1] + STAMP_TOLERANCE:
            self._stamps.append(stamp)
            self._values.append(value)
        else:
            i = bisect.bisect_left(self._stamps, stamp - STAMP_TOLERANCE)
            if i < len(self._stamps) and abs(self._stamps[i] - stamp) <= STAMP_TOLERANCE:
                self._values[i] = value
            else:
                self._stamps.insert(i, stamp)
                self._values.insert(i, value)
        self._prune()

    def _prune(self) -> None:
        stamps = self._stamps
        cutoff = stamps[-1] - self._max_age
        # Keep the newest sample at or before the cutoff for the ZOH: there is
        # something to drop only when the second oldest is at or before it.
        if len(stamps) < 2 or stamps[1] > cutoff:
            return
        i = bisect.bisect_right(stamps, cutoff) - 1
        if i > 0:
            del self._stamps[:i]
            del self._values[:i]

    def samples_at(self, t: float, count: int = 2) -> List[Tuple[float, T]]:
        """Return the newest ``count`` samples no newer than ``t``, oldest first."""
        i = bisect.bisect_right(self._stamps, t + STAMP_TOLERANCE)
        lo = max(0, i - count)
        return list(zip(self._stamps[lo:i], self._values[lo:i]))

    def sample_at(self, t: float) -> Optional[Tuple[float, T]]:
        """Return (stamp, value) of the newest sample no newer than ``t``."""
        i = bisect.bisect_right(self._stamps, t + STAMP_TOLERANCE) - 1
        if i < 0:
            return None
        return self._stamps[i], self._values[i]


def consensus_input(own: Tuple[float, float],
                    neighbours: Sequence[Tuple[float, float]]) -> Tuple[float, float]:
    """
    Return (u_x, u_y): the mean offset from ``own`` to the ``neighbours``.

    With no neighbours the input is (0, 0).
    """
    count = len(neighbours)
    if count == 0:
        return 0.0, 0.0
    mean_x = sum(float(p[0]) for p in neighbours) / count
    mean_y = sum(float(p[1]) for p in neighbours) / count
    return mean_x - float(own[0]), mean_y - float(own[1])
