"""
The planar laser's geometry, shared by the agents and the simulator.

A scan is a row of ranges at beam angles centred on the heading (radians,
positive to the left, REP 103).  The simulator casts its beams at these
angles and the agent reads a ``sensor_msgs/LaserScan`` back onto them, so the
one definition lives here, in the core.
"""

from typing import Callable

import numpy as np


def beam_angles(beams: int, fov: float) -> np.ndarray:
    """Return the beam angles of a scan centred on the heading (rad)."""
    if beams < 2:
        raise ValueError(f'a scan needs at least 2 beams, got {beams}')
    return np.linspace(-fov / 2.0, fov / 2.0, beams)


def has_offset(mount) -> bool:
    """Return True when a scanner mount ``(x, y, yaw)`` is not at the robot's centre."""
    return any(v != 0.0 for v in mount)


def laser_origins(poses: np.ndarray, mount) -> tuple:
    """
    Return the scanners' origins (n, 2) and headings (n,) of robots at ``poses`` (n, 3).

    ``mount`` is ``(x, y, yaw)`` in the body frame (x forward, y left).
    """
    poses = np.asarray(poses, dtype=float)
    mx, my, myaw = mount
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    origins = np.column_stack([poses[:, 0] + c * mx - s * my, poses[:, 1] + s * mx + c * my])
    return origins, poses[:, 2] + myaw


def centre_scan(ranges, angles, mount) -> tuple:
    """
    Return a scan seen from the robot's centre: (ranges, bearings) of the same readings.

    The scanner at ``mount`` = (x, y, yaw) in the body frame measured ``ranges``
    at beam ``angles``; each reading is the point it hit, given here by its
    distance and bearing from the robot's centre, which is what the avoidance
    rules measure from.  Readings without a return (``inf``, NaN, negative)
    keep their value and take the bearing of their beam from the mount.
    """
    r = np.asarray(ranges, dtype=float)
    a = np.asarray(angles, dtype=float) + mount[2]
    with np.errstate(invalid='ignore'):
        valid = np.isfinite(r) & (r >= 0.0)
    rr = np.where(valid, r, 0.0)
    px, py = mount[0] + rr * np.cos(a), mount[1] + rr * np.sin(a)
    return np.where(valid, np.hypot(px, py), r), np.where(valid, np.arctan2(py, px), a)


def ranges_to_discs(angles, heading: float, origin, centres, radius: float) -> np.ndarray:
    """
    Return the distance along each beam to the nearest of some discs (``inf``: none).

    Beams leave ``origin`` (x, y) at ``heading + angles``; ``centres`` (k, 2)
    are discs of ``radius``.  An origin inside a disc sees it at distance 0.
    """
    angles = np.asarray(angles, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if not len(centres):
        return np.full(len(angles), np.inf)
    dx, dy = np.cos(heading + angles)[:, None], np.sin(heading + angles)[:, None]
    fx, fy = origin[0] - centres[None, :, 0], origin[1] - centres[None, :, 1]
    fd = dx * fx + dy * fy                                   # (b, k)
    c = fx * fx + fy * fy - radius * radius
    disc = fd * fd - c
    with np.errstate(invalid='ignore'):
        t = -fd - np.sqrt(disc)
    t = np.where(c <= 0.0, 0.0, t)                           # inside: touching
    return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf).min(axis=1)


class LazyScan:
    """
    A scan (ranges, angles) whose ranges are cast when they are first read.

    It reads like the pair ``(ranges, angles)``: ``scan[0]``, ``scan[1]`` and
    ``ranges, angles = scan``.  ``cast()`` gives the ranges, once; a control
    step that does not read them (a robot at rest, reversing, or turning on
    the spot reads no scan) never casts them.  A simulator must cast from
    the poses the scan belongs to, whenever the read comes.
    """

    __slots__ = ('_cast', '_ranges', '_angles')

    def __init__(self, cast: Callable[[], np.ndarray], angles):
        """Read the ranges from ``cast()`` when first asked for; ``angles`` are the beams'."""
        self._cast = cast
        self._ranges = None
        self._angles = angles

    @property
    def was_cast(self) -> bool:
        """Return True once the ranges have been read."""
        return self._ranges is not None

    def __len__(self) -> int:
        """Return 2: it is a pair."""
        return 2

    def __getitem__(self, index: int):
        """Return the ranges (0) or the angles (1), as the pair would."""
        if index in (1, -1):
            return self._angles
        if index in (0, -2):
            if self._ranges is None:
                self._ranges = self._cast()
            return self._ranges
        raise IndexError(f'a scan is a pair (ranges, angles); index {index} is out of range')


__all__ = ['beam_angles', 'centre_scan', 'has_offset', 'laser_origins', 'LazyScan',
           'ranges_to_discs']
