"""
Judging a run: lasting consensus from true positions, and the tallies.

Consensus is reached at the first step from which every agent is at rest
(v = 0 and omega = 0) with r_i <= ccr, where r_i is computed from *true*
positions: the distance from agent i to the mean of all its neighbours in
the adjacency (heard or not), and stays so to the end of the run.

A false consensus is an agent that ends the run halted at a remembered
consensus point while it hears none of its neighbours (history following's
known flaw, paper Fig. 7).
"""

from typing import Optional, Sequence

from consensus_agent.behaviours import Mode
from consensus_sim import kernels
from consensus_sim.contacts import ContactLog
from consensus_sim.recording import Outcome, RunResult
import numpy as np


def true_radii(states: np.ndarray, adjacency) -> np.ndarray:
    """
    Return r_i from true positions for every step: (K+1, n).

    Sums over the edges of the adjacency (its nonzero entries) rather than
    over all n x n pairs: equal to the dense sum to rounding (1e-13 px
    measured at 1000 robots) and 14 times faster there (0.30 s against
    4.2 s for 800 steps of a k-nearest group).  Each robot's weighted
    neighbours are added one after the other in the order of their index,
    so the compiled sum (:func:`consensus_sim.kernels.neighbour_offsets`,
    where the kernels run) is equal to the bit and several times faster.
    """
    a = np.asarray(adjacency, dtype=float)
    pos = states[..., 0:2]
    rows, cols = np.nonzero(a)
    weights = a[rows, cols]
    per_row = a.sum(axis=1)
    if len(rows) == 0 or np.any(per_row == 0.0):
        d = np.einsum('ij,kjd->kid', a, pos) / per_row[None, :, None] - pos
        return np.hypot(d[..., 0], d[..., 1])
    starts = np.searchsorted(rows, np.arange(a.shape[0]))
    if kernels.use_compiled():
        return np.hypot(*kernels.neighbour_offsets(states, cols, weights, starts, per_row))
    # Round m adds each robot's m-th neighbour, for the robots that have one
    # (every robot has a first).
    degree = np.diff(np.append(starts, len(cols)))
    total = pos[:, cols[starts], :] * weights[starts][None, :, None]
    for m in range(1, int(degree.max())):
        have = np.nonzero(degree > m)[0]
        edge = starts[have] + m
        total[:, have] = total[:, have] + pos[:, cols[edge], :] * weights[edge][None, :, None]
    d = total / per_row[None, :, None] - pos
    return np.hypot(d[..., 0], d[..., 1])


def consensus_flags(result: RunResult) -> np.ndarray:
    """Return for every step whether all agents are at rest inside ccr."""
    states = result.states
    r = true_radii(states, result.scenario.adjacency)
    at_rest = (states[..., 3] == 0.0) & (states[..., 4] == 0.0)
    flags = np.all(at_rest & (r <= result.scenario.consensus.ccr), axis=1)
    flags[0] = False
    return flags


def first_lasting(flags: np.ndarray) -> Optional[int]:
    """Return the first index from which ``flags`` stays True, or None."""
    if len(flags) == 0 or not flags[-1]:
        return None
    false_at = np.nonzero(~flags)[0]
    return int(false_at[-1]) + 1 if len(false_at) else 0


def path_lengths(states: np.ndarray) -> np.ndarray:
    """Return each agent's travelled distance, (n,)."""
    d = np.diff(states[..., 0:2], axis=0)
    return np.hypot(d[..., 0], d[..., 1]).sum(axis=0)


def last_to_rest(states: np.ndarray) -> int:
    """Return the index of the agent that was last seen moving."""
    moving = (states[..., 3] != 0.0) | (states[..., 4] != 0.0)      # (K+1, n)
    last = np.where(moving.any(axis=0),
                    len(moving) - 1 - np.argmax(moving[::-1], axis=0), -1)
    return int(np.argmax(last))


def evaluate_counts(result: RunResult, backtracks: Sequence[int],
                    disconnected_steps: Sequence[int], contacts: ContactLog) -> Outcome:
    """
    Return the outcome of a run from recorded states and per-agent tallies.

    The ROS simulator node, which learns the tallies from the agents' status
    topics, judges its runs with this same function.
    """
    period = result.scenario.step_s
    step = first_lasting(consensus_flags(result))
    final_modes = [Mode(m) for m in result.modes[-1]]
    false_agents = [i + 1 for i, m in enumerate(final_modes) if m == Mode.HISTORY_HALTED]
    centroid = result.states[-1, :, 0:2].mean(axis=0)
    backtracks = [int(b) for b in backtracks]
    last = last_to_rest(result.states) if step is not None else None
    return Outcome(
        reached=step is not None,
        step=step,
        time_s=None if step is None else round(step * period, 9),
        steps_run=result.steps,
        backtracks=backtracks,
        path_length=[round(float(x), 6) for x in path_lengths(result.states)],
        disconnected_s=[round(d * period, 9) for d in disconnected_steps],
        false_consensus=bool(false_agents),
        false_consensus_agents=false_agents,
        collisions=contacts.count,
        collisions_per_agent=list(contacts.per_agent),
        contacts=contacts.breakdown(result.mode_names),
        consensus_point=(float(centroid[0]), float(centroid[1])),
        last_agent=None if last is None else last + 1,
        backtracks_last=None if last is None else backtracks[last],
    )
