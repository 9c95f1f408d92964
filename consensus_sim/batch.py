"""
The headless batch simulator: every agent through the core, in lock-step.

Step k (1-based) runs at t = (k - 1) T on the states after step k - 1:

1. each robot broadcasts its position, stamped t; a broadcast from j reaches i
   when A[i][j] = 1 and neither is inside a no-comm zone
   (:func:`consensus_agent.group.open_links`);
2. each robot's laser is cast;
3. each agent steps (:meth:`consensus_agent.behaviours.Agent.step`);
   steps 1 and 3 are :meth:`consensus_agent.group.AgentGroup.step`, which
   the swarm node runs too;
4. the bases integrate the commands over one period.

The run is deterministic: there is no randomness in it but what the scenario
and seed put there.  It stops early once every robot has been at rest in a
holding mode long enough for every delayed message to have arrived: from such
a fixed point nothing can change any more, so the outcome is exact.
"""

import math
from typing import Callable, Optional, Sequence

from consensus_agent.behaviours import BEHAVIOURS, Mode, MODE_NAMES
from consensus_agent.group import AgentGroup
from consensus_agent.scenario import Scenario
from consensus_sim.bases import Bases
from consensus_sim.contacts import ContactLog
from consensus_sim.outcome import evaluate_counts
from consensus_sim.recording import RunResult
import numpy as np

#: Modes in which a robot at rest stays at rest until someone else moves.
HOLDING_MODES = frozenset({Mode.HALTED, Mode.HISTORY_HALTED, Mode.WAIT})
_HOLDING_VALUES = np.array(sorted(int(m) for m in HOLDING_MODES))
#: Indexed by a mode's value: whether it is a holding mode (np.isin's answer, faster).
_HOLDING_TABLE = np.isin(np.arange(len(Mode)), _HOLDING_VALUES)


def settled_step(states: np.ndarray, modes: np.ndarray, previous_modes: np.ndarray) -> bool:
    """
    Return True when every robot is at rest in an unchanged holding mode.

    ``states`` is (n, 5) after the step, ``modes`` and ``previous_modes`` the
    modes of this step and the one before.  After :func:`settle_steps` such
    steps in a row, nothing can change any more.
    """
    if states[:, 3:5].any():        # some v or omega not zero (NaN included)
        return False
    modes = np.asarray(modes)
    if modes.size and 0 <= modes.min() and modes.max() < len(_HOLDING_TABLE):
        holding = _HOLDING_TABLE[modes].all()
    else:                           # no mode, or a value that is none
        holding = np.isin(modes, _HOLDING_VALUES).all()
    return bool(holding and np.array_equal(modes, previous_modes))


def settle_steps(scenario: Scenario) -> int:
    """Return how many steps at rest prove that a run has reached a fixed point."""
    delays = [d for row in scenario.link_delay_s for d in row]
    delay = max(delays + [scenario.consensus.processing_delay_s])
    return int(math.ceil(delay / scenario.step_s)) + 3


def simulate(scenario: Scenario, behaviour: Optional[str] = None, seed: Optional[int] = None,
             steps: Optional[int] = None, early_stop: bool = True, lasers: bool = True,
             on_step: Optional[Callable[[int], None]] = None) -> RunResult:
    """Run ``scenario`` with ``behaviour`` for up to ``steps`` steps."""
    behaviour = behaviour or scenario.behaviour
    if behaviour not in BEHAVIOURS:
        raise ValueError(f'unknown behaviour {behaviour!r}; expected one of '
                         f'{", ".join(BEHAVIOURS)}')
    seed = scenario.seed if seed is None else seed
    steps = scenario.consensus.step_max if steps is None else int(steps)
    if steps < 1:
        raise ValueError(f'steps must be >= 1, got {steps}')
    n, period = scenario.n, scenario.step_s
    bases = Bases(scenario)
    group = AgentGroup(scenario, behaviour)
    angles = bases.world.angles

    states = np.empty((steps + 1, n, 5))
    modes = np.zeros((steps + 1, n), dtype=np.int8)
    heard = np.zeros((steps + 1, n), dtype=np.int16)
    states[0] = bases.as_array()
    settle = settle_steps(scenario)
    quiet = 0
    last = steps
    for k in range(1, steps + 1):
        t = (k - 1) * period
        # Scans are cast only for the agents that read them this step.
        scans = bases.scanner() if lasers else None
        rear = bases.scanner(rear=True) if lasers and scenario.laser.rear else None
        out = group.step(t, states[k - 1], scans, angles if lasers else None,
                         rear_scans=rear)
        modes[k] = out.modes
        heard[k] = out.heard
        bases.apply(out.commands.tolist(), modes=out.modes)
        states[k] = bases.as_array()
        if on_step is not None:
            on_step(k)
        quiet = quiet + 1 if settled_step(states[k], modes[k], modes[k - 1]) else 0
        if early_stop and quiet >= settle:
            last = k
            break
    return finish_run(scenario, behaviour, seed, states, modes, heard, last, steps,
                      group.backtracks(), group.disconnected_steps(), bases.contacts)


def finish_run(scenario: Scenario, behaviour: str, seed: int, states: np.ndarray,
               modes: np.ndarray, heard: np.ndarray, last: int, steps: int,
               backtracks: Sequence[int], disconnected_steps: Sequence[int],
               contacts: ContactLog) -> RunResult:
    """
    Return the judged :class:`RunResult` of a run stepped to step ``last``.

    ``states``, ``modes`` and ``heard`` are the preallocated records (rows
    0..``steps``), cut to ``last + 1`` rows here; step 0 is STARTUP.  The
    per-agent path (:func:`simulate`) and the vectorised one both end here.
    """
    modes[0] = int(Mode.STARTUP)
    result = RunResult(scenario=scenario, behaviour=behaviour, seed=seed,
                       t=np.arange(last + 1) * scenario.step_s, states=states[:last + 1],
                       modes=modes[:last + 1], mode_names=MODE_NAMES, heard=heard[:last + 1],
                       outcome=None)
    result.outcome = evaluate_counts(result, backtracks, disconnected_steps, contacts)
    record_contacts(result, contacts)
    result.extra['step_max'] = steps
    return result


def record_contacts(result: RunResult, contacts: ContactLog) -> None:
    """Keep the contact events of a run in ``result.extra`` (summary.json, figures)."""
    ids = [r.id for r in result.scenario.robots]
    result.extra['collision_points'] = list(contacts.points)
    result.extra['contact_events'] = [
        {'step': e.step, 't': round(e.step * result.scenario.step_s, 9), 'robot': ids[e.robot],
         'kind': e.kind, 'other': ids[e.other] if e.kind == 'robot' else e.other,
         'state': result.mode_names[e.mode] if e.mode is not None else None,
         'x': e.x, 'y': e.y}
        for e in contacts.events]
