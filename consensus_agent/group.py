"""
Several agents stepped together: the batch simulator's loop and the swarm node's.

An :class:`AgentGroup` hosts the core :class:`consensus_agent.behaviours.Agent`
of some robots of a scenario (all of them in the batch simulator, a subset in
a swarm process).  One :meth:`AgentGroup.step` is one control step of every
hosted agent at time t, in the batch simulator's order of events:

1. broadcasts: each sender's position (a hosted agent's own, or a row that
   another process published) reaches each hosted agent that hears it
   (A[i][j] = 1), unless the sender or the receiver is inside a no-comm zone
   (:func:`open_links`, the same zone test for every caller);
2. each hosted agent steps on its state and laser scan;
3. the commands, modes and neighbour counts come back as arrays.

Plain floats and numpy arrays in and out, in the scenario's units; no ROS.
"""

from dataclasses import dataclass
import functools
from typing import Callable, Optional, Sequence, Tuple, Union

from consensus_agent.behaviours import Agent, AgentParams, BEHAVIOURS
from consensus_agent.geometry import PolygonSet
from consensus_agent.laser import LazyScan
from consensus_agent.model import UnicycleState
from consensus_agent.scenario import Scenario
import numpy as np


def open_links(zone_set: PolygonSet, receivers: np.ndarray, senders: np.ndarray,
               hears: np.ndarray) -> Tuple[np.ndarray, int]:
    """
    Return which of the links ``hears`` are open, and how many the zones closed.

    ``receivers`` (m, 2) and ``senders`` (s, 2) are positions, ``hears`` an
    (m, s) boolean matrix of the links that exist (receiver k hears sender
    l).  A link is open unless its sender or its receiver is inside a zone.
    """
    hears = np.asarray(hears, dtype=bool)
    if not len(zone_set) or not hears.any():
        return hears, 0
    inside = zone_set.contains(np.concatenate([np.asarray(receivers, dtype=float),
                                               np.asarray(senders, dtype=float)]))
    m = len(receivers)
    closed = hears & (inside[:m, None] | inside[None, m:])
    return hears & ~closed, int(closed.sum())


#: Scans of a group: an (m, beams) array, or a function of the row k giving row k.
Scans = Union[np.ndarray, Callable[[int], np.ndarray]]


def _scan(scans: Optional[Scans], k: int, angles: np.ndarray):
    """Return agent k's scan (ranges, angles), cast when read if ``scans`` is a function."""
    if scans is None:
        return None
    if callable(scans):
        return LazyScan(functools.partial(scans, k), angles)
    return scans[k], angles


@dataclass
class GroupStep:
    """What one step of a group returns, one row per hosted agent."""

    commands: np.ndarray        # (m, 2): v, omega
    modes: np.ndarray           # (m,) int: Mode values
    heard: np.ndarray           # (m,) int: neighbours heard
    dropped_in_zone: int        # broadcasts the zones closed this step


class AgentGroup:
    """The core agents of some robots of a scenario, stepped together."""

    def __init__(self, scenario: Scenario, behaviour: str,
                 ids: Optional[Sequence[int]] = None):
        """Host robots ``ids`` (1-based; default every robot) with ``behaviour``."""
        if behaviour not in BEHAVIOURS:
            raise ValueError(f'unknown behaviour {behaviour!r}; expected one of '
                             f'{", ".join(BEHAVIOURS)}')
        all_ids = [r.id for r in scenario.robots]
        ids = list(all_ids if ids is None else ids)
        unknown = sorted(set(ids) - set(all_ids))
        if unknown or len(set(ids)) != len(ids) or not ids:
            raise ValueError(f'ids must be distinct robots of scenario {scenario.name} '
                             f'(1..{scenario.n}), got {ids}')
        self.scenario = scenario
        self.behaviour = behaviour
        self.ids = tuple(ids)
        rows = [i - 1 for i in self.ids]
        self.agents = [Agent(i, [j + 1 for j in scenario.neighbours(i - 1)], behaviour,
                             AgentParams.from_scenario(scenario, i - 1)) for i in self.ids]
        self._adjacency = np.asarray(scenario.adjacency, dtype=bool)[rows]   # (m, n)
        #: Which hosted robots have a laser (the others get no scan: no avoidance).
        self.lasers = [scenario.robots[i - 1].laser for i in self.ids]
        self.zone_set = PolygonSet(scenario.zones)
        #: Robots outside the group that some hosted agent hears (their rows
        #: must come from elsewhere).
        hosted = set(self.ids)
        self.remote_neighbours = tuple(sorted(
            j for j in range(1, scenario.n + 1)
            if j not in hosted and self._adjacency[:, j - 1].any()))
        #: Robots outside the group that hear some hosted agent (they need
        #: this group's rows).
        full = np.asarray(scenario.adjacency, dtype=bool)
        self.remote_listeners = tuple(sorted(
            j for j in range(1, scenario.n + 1)
            if j not in hosted and full[j - 1, rows].any()))
        self.dropped_in_zone = 0

    def __len__(self) -> int:
        """Return how many agents the group hosts."""
        return len(self.agents)

    def deliver(self, receivers: np.ndarray, sender_ids: Sequence[int], stamps: Sequence[float],
                positions: np.ndarray) -> int:
        """
        Hand broadcasts to the hosted agents that hear them; return how many.

        ``receivers`` (m, 2) are the hosted agents' own positions; sender k
        (id ``sender_ids[k]``) was at ``positions[k]`` at time ``stamps[k]``
        (s).  Broadcasts closed by a zone are counted in ``dropped_in_zone``.
        """
        sender_ids = np.asarray(sender_ids, dtype=int)
        if not len(sender_ids):
            return 0
        positions = np.asarray(positions, dtype=float)
        links, dropped = open_links(self.zone_set, receivers, positions,
                                    self._adjacency[:, sender_ids - 1])
        self.dropped_in_zone += dropped
        stamps = [float(s) for s in stamps]
        xs, ys = positions[:, 0].tolist(), positions[:, 1].tolist()
        ids = sender_ids.tolist()
        rows, cols = np.nonzero(links)
        for k, col in zip(rows.tolist(), cols.tolist()):
            self.agents[k].receive(ids[col], stamps[col], xs[col], ys[col])
        return len(rows)

    def step(self, t: float, states: np.ndarray, scans: Optional[Scans],
             angles: Optional[np.ndarray], remote: Optional[Tuple] = None,
             own_stamp: Optional[float] = None,
             rear_scans: Optional[Scans] = None) -> GroupStep:
        """
        Run one control step of every hosted agent at time ``t`` (s).

        ``states`` is (m, 5) (x, y, phi, v, omega) in the order of ``ids``,
        ``scans`` (m, beams) ranges for beam ``angles`` (None: no lasers).
        The hosted agents broadcast their own positions stamped ``own_stamp``
        (default ``t``: the time the states were sampled); ``remote`` =
        (ids, stamps, positions) adds broadcasts from robots outside the group.
        ``rear_scans`` (m, beams) are the scans looking backward, where the
        robots have a rear scanner (``laser.rear``), at the same ``angles``.
        Either kind of scans may instead be a function of the row k giving
        agent k's ranges: a simulator's, called only for the scans an agent
        reads (:class:`consensus_agent.laser.LazyScan`).
        """
        states = np.asarray(states, dtype=float)
        own = states[:, :2]
        stamp = t if own_stamp is None else own_stamp
        sender_ids, stamps, positions = list(self.ids), [stamp] * len(self), own
        if remote is not None and len(remote[0]):
            sender_ids = sender_ids + list(remote[0])
            stamps = stamps + list(remote[1])
            positions = np.concatenate([own, np.asarray(remote[2], dtype=float)])
        before = self.dropped_in_zone
        self.deliver(own, sender_ids, stamps, positions)
        commands, modes, heard = [], [], []
        for k, (agent, row) in enumerate(zip(self.agents, states.tolist())):
            laser = self.lasers[k]
            cmd = agent.step(t, UnicycleState(*row),
                             _scan(scans, k, angles) if laser else None,
                             _scan(rear_scans, k, angles) if laser else None)
            commands.append((cmd.v, cmd.omega))
            modes.append(cmd.mode)
            heard.append(len(cmd.heard))
        return GroupStep(np.array(commands, dtype=float).reshape(len(self), 2),
                         np.array(modes, dtype=np.int8), np.array(heard, dtype=np.int16),
                         self.dropped_in_zone - before)

    def backtracks(self) -> list:
        """Return each hosted agent's back-track count."""
        return [a.counters.backtracks for a in self.agents]

    def disconnected_steps(self) -> list:
        """Return each hosted agent's count of steps without a neighbour heard."""
        return [a.counters.disconnected_steps for a in self.agents]

    def reset(self) -> None:
        """Start every hosted agent over (e.g. after a clock jump)."""
        for agent in self.agents:
            agent.reset()
        self.dropped_in_zone = 0


__all__ = ['AgentGroup', 'GroupStep', 'open_links']
