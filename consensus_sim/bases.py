"""
The simulated differential-drive bases: command in, motion out.

One :class:`Bases` holds every robot of a scenario.  A command is limited to
the scenario's velocity and acceleration limits and integrated exactly by the
unicycle model (:mod:`consensus_agent.model`).  A move that would push a
robot's disc into a wall or obstacle is refused: the robot stays where it was,
at rest, and a collision is counted.  Robots that touch each other are counted
too (they are not pushed apart).  For a large fleet the laser, the wall and
obstacle test and the contacts are culled (:mod:`consensus_sim.culling`), with
results equal to the bit.
"""

from typing import Collection, List, Sequence, Tuple

from consensus_agent.model import limit_command, step, UnicycleState
from consensus_agent.scenario import Scenario
from consensus_sim.culling import CulledBlocked, robot_contacts_fast, SubsetLaser
from consensus_sim.world import ContactTracker, World
import numpy as np


class Bases:
    """All simulated bases of a scenario."""

    def __init__(self, scenario: Scenario, world: World = None):
        """Place every robot at its start pose, at rest."""
        self.scenario = scenario
        self.world = world if world is not None else World(scenario)
        self._laser = SubsetLaser(self.world)
        self._blocked = CulledBlocked(self.world)
        self._all = np.arange(scenario.n)
        self.states: List[UnicycleState] = [
            UnicycleState(r.x, r.y, r.heading) for r in scenario.robots]
        self.contacts = ContactTracker(scenario.n)
        self.contacts.update(self._contacts(self.positions()), self.positions())

    def positions(self) -> np.ndarray:
        """Return an (n, 2) array of robot positions."""
        return np.array([(s.x, s.y) for s in self.states], dtype=float)

    def poses(self) -> np.ndarray:
        """Return an (n, 3) array of x, y, phi."""
        return np.array([(s.x, s.y, s.phi) for s in self.states], dtype=float)

    def as_array(self) -> np.ndarray:
        """Return an (n, 5) array of x, y, phi, v, omega."""
        return np.array([s.as_tuple() for s in self.states], dtype=float)

    def scan(self) -> np.ndarray:
        """Return every robot's laser ranges, (n, beams)."""
        poses = self.poses()
        return self._laser.scan(self._all, poses[:, 0:2].copy(), poses[:, 2].copy())

    def apply(self, commands: Sequence[Tuple[float, float]],
              halt: Collection[int] = ()) -> None:
        """
        Advance every base by one period under (v, omega) commands.

        The bases whose indices are in ``halt`` stop within this step whatever
        their command and deceleration limit: an emergency stop, which the
        simulator uses for a base whose ``cmd_vel`` timed out.
        """
        period = self.scenario.step_s
        limits = self.scenario.motion
        proposed = []
        for i, (state, (v_cmd, omega_cmd)) in enumerate(zip(self.states, commands)):
            if i in halt:
                v_new, omega_new = 0.0, 0.0
            else:
                v_new, omega_new = limit_command(state, v_cmd, omega_cmd, limits, period)
            proposed.append(step(state, v_new, omega_new, period))
        pos = np.array([(s.x, s.y) for s in proposed], dtype=float)
        blocked = self._blocked(pos)
        for i in np.nonzero(blocked)[0]:
            old = self.states[i]
            proposed[i] = UnicycleState(old.x, old.y, proposed[i].phi, 0.0, proposed[i].omega)
            pos[i] = (old.x, old.y)
        self.states = proposed
        contacts = self._contacts(pos) | {(int(i), -1) for i in np.nonzero(blocked)[0]}
        self.contacts.update(contacts, pos)

    def _contacts(self, pos: np.ndarray):
        return robot_contacts_fast(self.world, pos)
