"""
Which simulator runs a scenario: the per-agent one or the vectorised one.

Both give the same run, state for state (``test/test_vectorised.py`` holds
them equal on the shipped scenarios, on generated arenas and on culled
fleets, for every behaviour the vectorised path mirrors); they differ in
speed.  The per-agent path (:func:`consensus_sim.batch.simulate`) runs every
behaviour and option; the vectorised one
(:func:`consensus_sim.vectorised.simulate_vectorised`) steps all agents as
arrays and is the faster from about a dozen robots on: measured with the
kernels compiled, 1.5-1.9 times at 12 robots, 1.6-2.3 at 20, 3.9 at 100 and
6-10 at 255 (docs/speed.md).  :func:`simulate_auto` takes the vectorised
path where it mirrors the scenario and the fleet has at least
:data:`VECTORISED_FROM` robots, else the per-agent one; ``consensus-batch
run --path`` and the study use it.  :func:`simulate_batch` runs several
runs at once: those that share their settings go through
:func:`consensus_sim.vectorised.simulate_many` as one array problem, which
is faster than the per-agent path from a handful of six-robot arenas on;
the study gives it each engine task's runs.
"""

from typing import Dict, List, Optional, Tuple

#: The paths :func:`simulate_auto` takes: ``auto`` chooses, the others force one.
PATHS = ('auto', 'agents', 'vectorised')

#: The smallest fleet that ``auto`` runs on the vectorised path (at six robots
#: the two paths are about as fast: 0.84-1.52 times over the study's arenas,
#: by behaviour, in three measurements; bench/bench_paths.py).
VECTORISED_FROM = 12

#: The fewest runs of smaller fleets that :func:`simulate_batch` steps as one
#: array problem (many arenas share the array work of a step; bench/bench_many.py).
MANY_FROM = 4
#: The most robots in one such array problem (its records: 2,501 steps x 1,024
#: robots x 5 states is about 100 MB); a larger group is cut into several.
MANY_ROBOTS = 1024


def choose_path(scenario, behaviour: Optional[str] = None, path: str = 'auto') -> str:
    """
    Return the path (``agents`` or ``vectorised``) that runs ``scenario``.

    ``path`` ``auto`` chooses as the module docstring says; ``agents`` and
    ``vectorised`` are taken as asked (:func:`simulate_auto` then refuses a
    vectorised run that path does not mirror, with a ValueError naming what).
    """
    if path not in PATHS:
        raise ValueError(f'path {path!r}: expected one of {", ".join(PATHS)}')
    if path == 'auto':
        from consensus_sim.vectorised import mirrors    # the simulators load on first use
        return 'vectorised' if (scenario.n >= VECTORISED_FROM and
                                mirrors(scenario, behaviour)) else 'agents'
    return path


def simulate_auto(scenario, behaviour: Optional[str] = None, seed: Optional[int] = None,
                  steps: Optional[int] = None, early_stop: bool = True, lasers: bool = True,
                  path: str = 'auto'):
    """
    Run ``scenario`` on the path :func:`choose_path` gives; the arguments are ``simulate``'s.

    Return the :class:`consensus_sim.recording.RunResult`; its ``extra['path']``
    names the path that ran it.
    """
    from consensus_sim.batch import simulate
    from consensus_sim.vectorised import simulate_vectorised
    chosen = choose_path(scenario, behaviour, path)
    if chosen == 'vectorised':
        return simulate_vectorised(scenario, behaviour, steps=steps, early_stop=early_stop,
                                   lasers=lasers, seed=seed)
    result = simulate(scenario, behaviour, seed=seed, steps=steps, early_stop=early_stop,
                      lasers=lasers)
    result.extra['path'] = 'agents'
    return result


def batch_groups(scenarios, behaviours) -> List[List[int]]:
    """
    Return the indices of ``scenarios`` in the groups that one array problem can run.

    Runs of one behaviour on arenas that share
    :func:`consensus_sim.vectorised.batch_signature` and that the vectorised
    path mirrors go together (in their order); any other run is a group of
    its own.  ``behaviours`` gives each run's behaviour.
    """
    from consensus_sim.vectorised import batch_signature, mirrors
    groups: Dict[Tuple[str, str], List[int]] = {}
    alone: List[List[int]] = []
    for k, (scenario, behaviour) in enumerate(zip(scenarios, behaviours)):
        if mirrors(scenario, behaviour):
            groups.setdefault((behaviour, batch_signature(scenario)), []).append(k)
        else:
            alone.append([k])
    return list(groups.values()) + alone


def simulate_batch(scenarios, behaviours, steps: Optional[int] = None) -> List:
    """
    Run each scenario with its behaviour; return the results in their order.

    Groups of :func:`batch_groups` with at least :data:`MANY_FROM` runs (or
    fleets of :data:`VECTORISED_FROM` robots) are stepped together by
    :func:`consensus_sim.vectorised.simulate_many`; the rest run one by one
    on :func:`simulate_auto`'s path.  Every result is the one
    :func:`simulate_auto` gives the run alone (test/test_simulate_many.py).
    """
    from consensus_sim.vectorised import simulate_many
    scenarios, behaviours = list(scenarios), list(behaviours)
    results: List = [None] * len(scenarios)
    for whole in batch_groups(scenarios, behaviours):
        for group in _by_robots(whole, [scenarios[k].n for k in whole]):
            if len(group) >= MANY_FROM or (len(group) > 1 and all(
                    scenarios[k].n >= VECTORISED_FROM for k in group)):
                done = simulate_many([scenarios[k] for k in group], behaviours[group[0]],
                                     steps=steps)
            else:
                done = [simulate_auto(scenarios[k], behaviours[k], steps=steps)
                        for k in group]
            for k, result in zip(group, done):
                results[k] = result
    return results


def _by_robots(group: List[int], robots: List[int]) -> List[List[int]]:
    """Return ``group`` cut into consecutive parts of at most :data:`MANY_ROBOTS` robots."""
    parts: List[List[int]] = [[]]
    total = 0
    for k, n in zip(group, robots):
        if parts[-1] and total + n > MANY_ROBOTS:
            parts.append([])
            total = 0
        parts[-1].append(k)
        total += n
    return parts


__all__ = ['batch_groups', 'choose_path', 'MANY_FROM', 'MANY_ROBOTS', 'PATHS', 'simulate_auto',
           'simulate_batch', 'VECTORISED_FROM']
