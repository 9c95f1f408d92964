"""
Time the simulator of two source trees side by side (a benchmark, not a test).

Each ``--tree`` is a checkout of this package (``git worktree add DIR REV``
makes one of an earlier commit).  One worker process per tree (``PYTHONPATH``
set to the tree) imports the package and warms up; then the same runs go to
the workers in turn, run by run, the order of the trees swapped every other
time, so that the two runs of a pair are a second apart and meet the same
load on this shared, noisy machine.  Printed per workload: each tree's
median, and the median over the pairs of the first tree's time over the
other's (the ratio to trust: it cancels the load that drifts between pairs),
and a digest of the runs' states, modes and outcomes per tree, so that a
speed-up that changed a result shows.  The workloads:

* ``six``: one six-agent run of ``paper_set1_5pct``, 800 full steps with
  lasers, for each behaviour, on the per-agent path (``batch.simulate``), or
  with ``--path vectorised`` on the vectorised one (``simulate_vectorised``);
* ``twenty``: the same in a generated arena of 20 robots (seed 0, 5 % zones,
  random adjacency);
* ``long``: the back-tracking run of a generated arena (seed 1, 10 % zones)
  over all 2,500 steps: the study's longest runs are back-tracking runs that
  reach the step limit;
* ``study``: the study's runs (early stop, as ``consensus-batch study`` runs
  them) of ``--arenas`` generated arenas (seeds from 0) x the zone fractions
  3 / 5 / 10 % x the four behaviours, their times summed per repeat;
* ``scale``: the vectorised path's 255 agents x 800 steps (``bench_scale.py``'s
  scenario, back-tracking, lasers on);
* ``robots``: the runs of a study of large arenas (``study --robots N``, N
  from ``--robots``), each as the study runs it (``study_runs.run_task``:
  early stop, whichever path the tree's study takes), ``--arenas`` seeds x
  the three fractions x the four behaviours; the digest is of the rows,
  without their key, code version, environment and time.

Start-up and compilation are not in these times (``bench_batch.py`` measures
a cold start).  Usage::

    .venv/bin/python bench/bench_compare.py --tree OLD --tree . [--repeats 5]
        [--arenas 2] [--robots 20] [--kernels numba]
        [--only six|twenty|study|long|scale|robots] [--path agents|vectorised]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

WORKER = r"""
import hashlib, json, sys, time
import numpy as np
from consensus_agent.scenario_loader import load_scenario
from consensus_sim.batch import simulate
from consensus_sim.generator import generated_scenario

from consensus_sim.large import large_scenario
from consensus_sim.vectorised import simulate_vectorised

six = load_scenario('paper_set1_5pct')
twenty = generated_scenario(0, 0.05, robots=20, adjacency='random')
large = large_scenario(255, seed=0, zone_fraction=0.03, obstacles=4)
simulate(six, 'history_backtrack', steps=100, early_stop=False)       # warm-up
simulate_vectorised(large, 'backtracking', steps=20, early_stop=False)
import consensus_sim
print('ready', consensus_sim.__file__, flush=True)
for line in sys.stdin:
    kind, *rest = line.split()
    run = simulate
    if kind in ('six', 'twenty'):
        scenario, behaviour, steps, early = (six if kind == 'six' else twenty), rest[0], 800, False
        if rest[1:] == ['vectorised']:
            run = simulate_vectorised
    elif kind == 'scale':
        scenario, behaviour, steps, early = large, 'backtracking', 800, False
        run = simulate_vectorised
    elif kind == 'robots':
        # One run of a study of large arenas, as the study runs it (its row).
        from consensus_sim.study_runs import run_task, Task
        from consensus_sim.sweep import Variant
        task = Task(int(rest[1]), float(rest[2]), rest[3], Variant(robots=int(rest[0])))
        started = time.perf_counter()
        row = run_task(task)
        seconds = time.perf_counter() - started
        kept = {k: v for k, v in row.items() if k not in ('key', 'code', 'env', 'wall_s')}
        digest = hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()
        print(json.dumps({'s': seconds, 'digest': digest}), flush=True)
        continue
    else:
        scenario = generated_scenario(int(rest[0]), float(rest[1]))
        behaviour, steps, early = rest[2], None, len(rest) < 4     # 'full': every step
    started = time.perf_counter()
    result = run(scenario, behaviour, steps=steps, early_stop=early)
    seconds = time.perf_counter() - started
    digest = hashlib.sha256()
    # The values, whatever the records' integer widths (heard was int8 on the
    # vectorised path before it was int16 on both).
    for array in (result.states, result.modes.astype(np.int64), result.heard.astype(np.int64)):
        digest.update(array.tobytes())
    digest.update(repr(result.outcome).encode())
    print(json.dumps({'s': seconds, 'digest': digest.hexdigest()}), flush=True)
"""

BEHAVIOURS = ('memoryless', 'backtracking', 'history', 'history_backtrack')
FRACTIONS = (0.03, 0.05, 0.10)


class Worker:
    """A process running the simulator of one tree, one run per request."""

    def __init__(self, tree: str, kernels: str):
        """Start the worker on ``tree`` and wait until it has warmed up."""
        tree = os.path.abspath(tree)
        env = dict(os.environ, PYTHONPATH=tree)
        if kernels:
            env['CONSENSUS_KERNELS'] = kernels
        # cwd: ``python -c`` puts the working directory first on sys.path.
        self.proc = subprocess.Popen([sys.executable, '-c', WORKER], env=env, text=True,
                                     cwd=tree, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        ready = self.proc.stdout.readline().split()
        if not ready or ready[0] != 'ready':
            raise RuntimeError(f'the worker on {tree} did not start')
        if not ready[1].startswith(tree + os.sep):
            raise RuntimeError(f'the worker on {tree} imported {ready[1]}')

    def run(self, request: str) -> dict:
        """Run one request (``six B`` or ``arena SEED FRACTION B``); return its time."""
        self.proc.stdin.write(request + '\n')
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        """Let the worker end."""
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def main() -> int:
    """Run the comparison and print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--tree', action='append', required=True,
                        help='a checkout of the package (give two)')
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--arenas', type=int, default=2,
                        help="arenas of the study's workload (default: %(default)s)")
    parser.add_argument('--kernels', default='',
                        help="CONSENSUS_KERNELS for both trees (default: the environment's)")
    parser.add_argument('--robots', type=int, default=20,
                        help="robots per arena of the 'robots' workload (default: %(default)s)")
    parser.add_argument('--only', choices=('six', 'twenty', 'study', 'long', 'scale', 'robots'),
                        help='one workload only')
    parser.add_argument('--path', choices=('agents', 'vectorised'), default='agents',
                        help="the simulator path of the 'six' and 'twenty' runs "
                             '(default: %(default)s)')
    args = parser.parse_args()
    if len(args.tree) != 2:
        parser.error('give exactly two --tree')
    path = '' if args.path == 'agents' else ' vectorised'
    workloads = {f'six{path}: ' + b: [f'six {b}{path}'] for b in BEHAVIOURS}
    workloads.update({f'twenty{path}: ' + b: [f'twenty {b}{path}'] for b in BEHAVIOURS})
    workloads['study: %d arenas x 3 fractions x 4 behaviours' % args.arenas] = [
        'arena %d %g %s' % (seed, fraction, b) for seed in range(args.arenas)
        for fraction in FRACTIONS for b in BEHAVIOURS]
    workloads['long: arena 1 at 10 %, back-tracking, 2500 full steps'] = [
        'arena 1 0.1 backtracking full']
    workloads['scale: 255 agents x 800 steps, vectorised'] = ['scale']
    workloads['robots: study runs of %d arenas of %d robots' % (args.arenas, args.robots)] = [
        'robots %d %d %g %s' % (args.robots, seed, fraction, b) for seed in range(args.arenas)
        for fraction in FRACTIONS for b in BEHAVIOURS]
    if args.only:
        workloads = {k: v for k, v in workloads.items() if k.startswith(args.only)}
    workers = [Worker(tree, args.kernels) for tree in args.tree]
    times = {name: ([], []) for name in workloads}
    digests = {name: (set(), set()) for name in workloads}
    try:
        for repeat in range(args.repeats):
            for name, requests in workloads.items():
                total = [0.0, 0.0]
                for k, request in enumerate(requests):
                    order = (0, 1) if (repeat + k) % 2 == 0 else (1, 0)
                    for w in order:
                        got = workers[w].run(request)
                        total[w] += got['s']
                        digests[name][w].add(got['digest'])
                for w in (0, 1):
                    times[name][w].append(total[w])
    finally:
        for worker in workers:
            worker.close()
    kernels = args.kernels or os.environ.get('CONSENSUS_KERNELS', 'auto')
    print(f'{args.repeats} repeats, kernels {kernels}; medians, and the median over the '
          "pairs of the first tree's time over the second's")
    print(f'{"workload":46s}{args.tree[0][-18:]:>20s}{args.tree[1][-18:]:>20s}'
          f'{"paired ratio":>14s}  results')
    for name in workloads:
        first, second = times[name]
        ratio = statistics.median(a / b for a, b in zip(first, second))
        same = digests[name][0] == digests[name][1]
        print(f'{name:46s}{statistics.median(first):18.3f} s{statistics.median(second):18.3f} s'
              f'{ratio:14.2f}  {"identical" if same else "DIFFER"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
