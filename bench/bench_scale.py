"""
Benchmark the batch simulator at scale (a benchmark, not a test).

Back-tracking, lasers on, no early stop, agent-steps per second
(robots x steps / wall time), medians over repeats, for

* N = 6: the shipped ``paper_set1_5pct``;
* N = 255 and N = 1000: ``consensus_sim.large`` scenarios (seed 0, k-nearest
  adjacency with k = 4 plus the tour ring, 3 % zones, N / 60 obstacles,
  40 000 px^2 of interior per robot).

Rows:

* the vectorised path (``simulate_vectorised``) over ``--steps`` (800);
* side by side, the per-agent path (``batch.simulate``) and the vectorised
  one over the same ``--per-agent-steps`` (N = 6: all 800; N = 255: 50,
  because the per-agent path takes about 0.2 s a step there); for N = 1000
  the per-agent path runs only with ``--per-agent-1000``, and then once for
  ``step_min + 5`` steps (5 beyond the broadcast-only start; its ray caster
  holds n x beams x n arrays: about 6 GB and 6-9 s a step);
* for every vectorised run, the part of the wall time spent judging the run
  (``consensus_sim.outcome.consensus_flags``, an n x n einsum per step).

Runs on an idle machine are the ones to quote: the load average is printed
before and after.  Usage::

    .venv/bin/python bench/bench_scale.py [--repeats N] [--sizes 6,255,1000]
        [--steps 800] [--per-agent-1000]
"""

import argparse
import os
import statistics
import sys
import time

from consensus_agent.scenario_loader import load_scenario
from consensus_sim.batch import simulate
from consensus_sim.large import large_scenario
from consensus_sim.outcome import consensus_flags
from consensus_sim.vectorised import simulate_vectorised

BEHAVIOUR = 'backtracking'


def scenario_for(n: int):
    """Return the benchmark scenario of ``n`` robots."""
    if n == 6:
        return load_scenario('paper_set1_5pct')
    return large_scenario(n, seed=0, zone_fraction=0.03, obstacles=max(1, n // 60))


def time_run(run, scenario, steps: int):
    """Return (wall time, time spent judging the run) of one run of ``steps`` steps."""
    started = time.perf_counter()
    result = run(scenario, BEHAVIOUR, steps=steps, early_stop=False, lasers=True)
    elapsed = time.perf_counter() - started
    assert result.steps == steps
    started = time.perf_counter()
    consensus_flags(result)
    return elapsed, time.perf_counter() - started


def measure(run, scenario, steps: int, repeats: int):
    """Return the medians and minimum over ``repeats`` runs."""
    walls, judging = zip(*(time_run(run, scenario, steps) for _ in range(repeats)))
    return statistics.median(walls), min(walls), statistics.median(judging)


def main() -> int:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--repeats', type=int, default=3, help='repeats of each run')
    parser.add_argument('--sizes', default='6,255,1000', help='robot counts, comma-separated')
    parser.add_argument('--steps', type=int, default=800, help='steps of a vectorised run')
    parser.add_argument('--per-agent-steps', type=int, default=50,
                        help='steps of the side-by-side runs for N > 6 (N = 6: --steps)')
    parser.add_argument('--per-agent-1000', action='store_true',
                        help='also run the per-agent path for N >= 1000 '
                             '(step_min + 5 steps, ~6 GB)')
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(',') if s]
    load = ' '.join(f'{x:.2f}' for x in os.getloadavg())
    print(f'machine: {os.cpu_count()} cores, load average {load}; {BEHAVIOUR}, lasers on, '
          f'no early stop, medians of {args.repeats}')
    rows = []
    for n in sizes:
        scenario = scenario_for(n)
        wall, low, judge = measure(simulate_vectorised, scenario, args.steps, args.repeats)
        rows.append((n, 'vectorised', args.steps, wall, low, judge))
        side_steps = args.steps if n <= 6 else args.per_agent_steps
        if n >= 1000:
            side_steps = min(side_steps, scenario.consensus.step_min + 5)
        if n < 1000 or args.per_agent_1000:
            repeats = args.repeats if n <= 255 else 1
            wall, low, judge = measure(simulate, scenario, side_steps, repeats)
            rows.append((n, 'per-agent', side_steps, wall, low, judge))
            if side_steps != args.steps:
                wall, low, judge = measure(simulate_vectorised, scenario, side_steps,
                                           args.repeats)
                rows.append((n, 'vectorised', side_steps, wall, low, judge))
        else:
            rows.append((n, 'per-agent', 0, float('nan'), float('nan'), float('nan')))
    print(f'{"N":>5s}  {"path":10s} {"steps":>5s}  {"median s":>9s}  {"min s":>8s}  '
          f'{"agent-steps/s":>13s}  {"judging s":>9s}')
    for n, path, steps, wall, low, judge in rows:
        if steps == 0:
            print(f'{n:5d}  {path:10s} {"-":>5s}  not run (use --per-agent-1000)')
            continue
        print(f'{n:5d}  {path:10s} {steps:5d}  {wall:9.3f}  {low:8.3f}  '
              f'{n * steps / wall:13.0f}  {judge:9.3f}')
    for n, path, steps, wall, low, _ in rows:
        if n == 255 and path == 'vectorised' and steps == 800:
            print(f'255 agents x 800 steps, vectorised: {wall:.2f} s (median), {low:.2f} s '
                  f'(best); goal < 1 s (issue 15: 2.7 s before)')
    load = ' '.join(f'{x:.2f}' for x in os.getloadavg())
    print(f'load average after: {load}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
