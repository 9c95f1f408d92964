"""
Checks on a peer's broadcast before it may reach the core.

A robot must not act on garbage: a broadcast is rejected when any value is
not finite or absurdly large, the orientation is not a unit quaternion, the
stamp is zero, older than ``max_age`` or more than ``max_future`` ahead of
the receiver's clock, the frame is not the shared world frame, or the sender
would have had to move faster than it can (a jump larger than
``v_max * dt + jump_tolerance`` since its last accepted sample).  Every
rejection is counted per reason.  Plain floats in, a reason out: the ROS
agent node feeds it from messages, tests feed it directly.
"""

from dataclasses import dataclass, field
import math
from typing import Dict, Optional, Tuple

REASONS = ('not_finite', 'too_large', 'bad_quaternion', 'zero_stamp', 'stale', 'future',
           'wrong_frame', 'jump', 'out_of_order')


@dataclass(frozen=True)
class PeerFilterParams:
    """Limits of a plausible broadcast; lengths in the core's unit, times in s."""

    v_max: float                    # the sender's top speed
    max_age: float = 2.0            # reject stamps older than this
    max_future: float = 0.5         # reject stamps ahead of our clock by more
    max_abs: float = 1e7            # |x|, |y| beyond this is garbage
    jump_tolerance: float = 5.0     # slack on v_max * dt (length unit)
    quaternion_tolerance: float = 1e-3
    frame_id: str = 'map'


@dataclass
class PeerFilter:
    """Stateful filter: remembers each peer's last accepted sample."""

    params: PeerFilterParams
    rejected: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    accepted: int = 0
    _last: Dict[int, Tuple[float, float, float]] = field(default_factory=dict)

    def check(self, peer: int, stamp: float, x: float, y: float,
              quaternion: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0),
              frame_id: str = 'map', now: Optional[float] = None) -> Optional[str]:
        """
        Return None to accept the broadcast, else the reason to reject it.

        ``now`` is the receiver's clock (s); without it the age checks are
        skipped.  An accepted sample becomes the reference for the next jump
        check of that peer.
        """
        reason = self._reason(peer, stamp, x, y, quaternion, frame_id, now)
        if reason is None:
            self.accepted += 1
            self._last[peer] = (stamp, x, y)
        else:
            self.rejected[reason] += 1
        return reason

    def forget(self, peer: Optional[int] = None) -> None:
        """Drop the jump reference of one peer, or of all (e.g. on a clock jump)."""
        if peer is None:
            self._last.clear()
        else:
            self._last.pop(peer, None)

    def _reason(self, peer, stamp, x, y, quaternion, frame_id, now) -> Optional[str]:
        p = self.params
        values = (stamp, x, y) + tuple(quaternion)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            return 'not_finite'
        if abs(x) > p.max_abs or abs(y) > p.max_abs:
            return 'too_large'
        norm = math.sqrt(sum(q * q for q in quaternion))
        if abs(norm - 1.0) > p.quaternion_tolerance:
            return 'bad_quaternion'
        if stamp == 0.0:
            return 'zero_stamp'
        if now is not None:
            if stamp < now - p.max_age:
                return 'stale'
            if stamp > now + p.max_future:
                return 'future'
        if frame_id != p.frame_id:
            return 'wrong_frame'
        last = self._last.get(peer)
        if last is not None:
            dt = stamp - last[0]
            if dt < 0.0:
                return 'out_of_order'
            if math.hypot(x - last[1], y - last[2]) > p.v_max * dt + p.jump_tolerance:
                return 'jump'
        return None
