"""
The two simulator paths side by side: the same runs, and their times (a benchmark, not a test).

Runs every study behaviour on the study's arenas: ``--arenas`` six-robot ones
(seeds from 0) at the zone fractions 3 / 5 / 10 %, and ``--large`` arenas of
``--robots`` robots at 5 % (``study --robots``), with the options for solid
robots where ``--safe`` is given (``contacts.SAFE_OPTIONS``, as ``run
--safe``), each on the per-agent path (``batch.simulate``) and on the
vectorised one (``vectorised.simulate_vectorised``), early stop as the study
runs them.
Prints, per fleet and behaviour, the summed times of both paths and their
ratio, and whether the runs were the same: bit-identical states, equal modes,
heard counts and outcomes (any difference is listed).  This is what
``consensus_sim.paths`` relies on.  Usage::

    .venv/bin/python bench/bench_paths.py [--arenas 40] [--large 10] [--robots 20]
        [--safe]
"""

import argparse
import sys
import time

from consensus_agent.scenario_loader import scenario_from_dict
from consensus_sim.batch import simulate
from consensus_sim.contacts import SAFE_OPTIONS
from consensus_sim.study_runs import resolve, Task
from consensus_sim.sweep import Variant
from consensus_sim.vectorised import simulate_vectorised
import numpy as np

BEHAVIOURS = ('memoryless', 'backtracking', 'history', 'history_backtrack')


def study_arena(seed: int, fraction: float, robots, sets):
    """Return the study's arena of ``seed`` (``robots`` None: the paper's six)."""
    run = resolve(Task(seed, fraction, 'backtracking', Variant(robots, tuple(sets))))
    return scenario_from_dict(run.scenario, run.scenario['name'])


def timed(run, scenario, behaviour):
    """Return (result, seconds) of one run."""
    started = time.perf_counter()
    result = run(scenario, behaviour)
    return result, time.perf_counter() - started


def identical(a, b) -> bool:
    """Return True when two runs are the same (states to the bit)."""
    return (a.states.shape == b.states.shape and np.array_equal(a.states, b.states)
            and np.array_equal(a.modes, b.modes) and np.array_equal(a.heard, b.heard)
            and a.outcome == b.outcome)


def main() -> int:
    """Run both paths and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--arenas', type=int, default=40, help='six-robot arenas (seeds)')
    parser.add_argument('--large', type=int, default=10, help='large arenas (seeds)')
    parser.add_argument('--robots', type=int, default=20, help='robots of a large arena')
    parser.add_argument('--safe', action='store_true',
                        help='with the options for solid robots (run --safe)')
    args = parser.parse_args()
    sets = SAFE_OPTIONS if args.safe else ()
    fleets = {
        '6 robots': [study_arena(s, z, None, sets) for s in range(args.arenas)
                     for z in (0.03, 0.05, 0.10)],
        f'{args.robots} robots': [study_arena(s, 0.05, args.robots, sets)
                                  for s in range(args.large)],
    }
    simulate_vectorised(fleets['6 robots'][0], 'history_backtrack', steps=20)   # warm-up
    differ, runs = [], 0
    print(f'{"fleet":10s} {"behaviour":18s} {"runs":>5s} {"per-agent s":>12s} '
          f'{"vectorised s":>13s} {"ratio":>6s}')
    for fleet, scenarios in fleets.items():
        for behaviour in BEHAVIOURS:
            totals = [0.0, 0.0]
            for scenario in scenarios:
                a, ta = timed(simulate, scenario, behaviour)
                v, tv = timed(simulate_vectorised, scenario, behaviour)
                totals[0] += ta
                totals[1] += tv
                runs += 1
                if not identical(a, v):
                    differ.append((scenario.name, behaviour))
            print(f'{fleet:10s} {behaviour:18s} {len(scenarios):5d} {totals[0]:12.2f} '
                  f'{totals[1]:13.2f} {totals[0] / totals[1]:6.2f}')
    print(f'{runs} runs on both paths: {runs - len(differ)} the same to the bit'
          + (f'; differ: {differ}' if differ else ''))
    return 1 if differ else 0


if __name__ == '__main__':
    sys.exit(main())
