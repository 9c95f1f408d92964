"""
The simulated differential-drive bases: command in, motion out.

One :class:`Bases` holds every robot of a scenario.  A command is limited to
the scenario's velocity and acceleration limits and integrated exactly by the
unicycle model (:mod:`consensus_agent.model`).  Bodies are solid
(:mod:`consensus_sim.contacts`): a robot whose step would carry it into
another robot, an obstacle or a wall stops at contact, found on the swept
motion of every robot at once; ``arena.contacts: pass_through`` keeps the old
rule (a move into a wall or obstacle is refused, robots overlap).  Contacts
are counted as events with their kind, the moving robot's mode and place
(:class:`consensus_sim.contacts.ContactLog`).  For a large fleet the laser,
the wall and obstacle test and the overlap search are culled
(:mod:`consensus_sim.culling`), with results equal to the bit.
"""

from typing import Callable, Collection, List, Optional, Sequence, Tuple

from consensus_agent.model import limit_command, step, UnicycleState
from consensus_agent.scenario import Scenario
from consensus_sim import kernels
from consensus_sim.contacts import ContactEvent, ContactLog, ContactSolver, resolve_step
from consensus_sim.culling import CulledBlocked, robot_contacts_fast, SubsetLaser
from consensus_sim.world import World
import numpy as np


class Bases:
    """All simulated bases of a scenario."""

    def __init__(self, scenario: Scenario, world: World = None):
        """Place every robot at its start pose, at rest."""
        self.scenario = scenario
        self.world = world if world is not None else World(scenario)
        self._laser = SubsetLaser(self.world)
        self._blocked = CulledBlocked(self.world)
        self._solver = ContactSolver(self.world)
        #: Limit and step the commands with the compiled loop (the same numbers),
        #: where the contact rule's kernels run (they warmed up when it was made).
        self._compiled = self._solver.compiled
        self._all = np.arange(scenario.n)
        self.states: List[UnicycleState] = [
            UnicycleState(r.x, r.y, r.heading) for r in scenario.robots]
        self.contacts = ContactLog(scenario.n)
        self.step_count = 0
        #: The last step's contacts (robots stopped, and by what) and, under the
        #: solid rule, its motion (:class:`consensus_sim.contacts.Motion`).
        self.last_contacts = []
        self.last_motion = None

    def positions(self) -> np.ndarray:
        """Return an (n, 2) array of robot positions."""
        return np.array([(s.x, s.y) for s in self.states], dtype=float)

    def poses(self) -> np.ndarray:
        """Return an (n, 3) array of x, y, phi."""
        return np.array([(s.x, s.y, s.phi) for s in self.states], dtype=float)

    def as_array(self) -> np.ndarray:
        """Return an (n, 5) array of x, y, phi, v, omega."""
        return np.array([s.as_tuple() for s in self.states], dtype=float)

    def scan(self, rear: bool = False) -> np.ndarray:
        """Return every robot's laser ranges, (n, beams); ``rear``: its rear scanner's."""
        poses = self.poses()
        return self._laser.scan(self._all, poses[:, 0:2].copy(), poses[:, 2].copy(),
                                rear=rear)

    def scanner(self, rear: bool = False) -> Callable[[int], np.ndarray]:
        """
        Return a function of robot k giving its laser ranges (beams,) now.

        The poses are taken now, so the ranges are those of :meth:`scan`'s
        row k whenever the function is called (before the bases move, or
        after); a robot's scan is cast only if it is asked for.
        """
        poses = self.poses()
        return self._laser.scanner(poses[:, 0:2], poses[:, 2], rear=rear)

    def apply(self, commands: Sequence[Tuple[float, float]], halt: Collection[int] = (),
              modes: Optional[Sequence[int]] = None,
              achieved: Optional[Sequence[Optional[Tuple[float, float]]]] = None
              ) -> List[ContactEvent]:
        """
        Advance every base by one period under (v, omega) commands.

        The bases whose indices are in ``halt`` stop within this step whatever
        their command and deceleration limit: an emergency stop, which the
        simulator uses for a base whose ``cmd_vel`` timed out.  ``modes``
        (each robot's behaviour mode this step) labels the contact events.
        ``achieved`` (optional, one entry per robot): the (v, omega) a base
        model (:mod:`consensus_sim.base_models`) reached at the end of this
        step, taken as they are instead of the limited command; None keeps the
        command for that robot.  The contact rule applies to every robot.
        Returns the contact events that began in this step.
        """
        period = self.scenario.step_s
        limits = self.scenario.motion
        start = self.as_array()
        n = len(self.states)
        if self._compiled and achieved is None:
            stopped = np.zeros(n, dtype=bool)
            stopped[[i for i in halt if 0 <= i < n]] = True
            v_new, omega_new, proposed = kernels.plant(start, np.asarray(commands, dtype=float),
                                                       stopped, limits, period)
        else:
            v_new, omega_new = np.empty(n), np.empty(n)
            proposed = np.empty((n, 5))
            for i, (state, (v_cmd, omega_cmd)) in enumerate(zip(self.states, commands)):
                if achieved is not None and achieved[i] is not None:
                    v, omega = achieved[i]
                elif i in halt:
                    v, omega = 0.0, 0.0
                else:
                    v, omega = limit_command(state, v_cmd, omega_cmd, limits, period)
                v_new[i], omega_new[i] = v, omega
                proposed[i] = step(state, v, omega, period).as_tuple()
        final, found, self.last_motion = resolve_step(
            self.scenario.arena.contacts, self._solver, self.world, self._blocked,
            lambda pos: robot_contacts_fast(self.world, pos), start, v_new, omega_new,
            proposed, period)
        self.states = [UnicycleState(*row) for row in final.tolist()]
        self.step_count += 1
        self.last_contacts = found
        return self.contacts.update(self.step_count, found, final, modes)
