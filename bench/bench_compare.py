"""
Time the simulator of two source trees side by side (a benchmark, not a test).

Each ``--tree`` is a checkout of this package (``git worktree add DIR REV``
makes one of an earlier commit); the same workloads run on each, in fresh
processes with ``PYTHONPATH`` set to the tree, alternating between the trees
``--repeats`` times (the machine is shared and noisy: interleaving spreads its
load over both), and the medians are printed side by side with their ratio
and the median of the ratios of each repeat's pair of runs:

* ``six``: one six-agent run of ``paper_set1_5pct``, 800 full steps with
  lasers, each behaviour, after one warm-up run in the same process;
* ``study``: the study's runs of ``--arenas`` generated arenas (seeds from 0)
  x the zone fractions 3 / 5 / 10 % x the four behaviours, one process, with
  early stop, as ``consensus-batch study`` runs them;

each also prints a digest of the runs' states, modes and outcomes, so that a
speed-up that changed a result shows. Usage::

    .venv/bin/python bench/bench_compare.py --tree OLD --tree . [--repeats 3]
        [--arenas 3] [--kernels numba]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

WORKLOAD = r"""
import hashlib, json, sys, time
from consensus_agent.scenario_loader import load_scenario
from consensus_sim.batch import simulate
from consensus_sim.generator import generated_scenario

BEHAVIOURS = ('memoryless', 'backtracking', 'history', 'history_backtrack')
which, arenas = sys.argv[1], int(sys.argv[2])
digest = hashlib.sha256()


def record(result):
    for array in (result.states, result.modes, result.heard):
        digest.update(array.tobytes())
    digest.update(repr(result.outcome).encode())


out = {}
if which == 'six':
    scenario = load_scenario('paper_set1_5pct')
    simulate(scenario, 'history_backtrack', steps=100, early_stop=False)     # warm-up
    for behaviour in BEHAVIOURS:
        started = time.perf_counter()
        result = simulate(scenario, behaviour, steps=800, early_stop=False)
        out[behaviour] = time.perf_counter() - started
        record(result)
else:
    scenarios = [generated_scenario(seed, fraction) for seed in range(arenas)
                 for fraction in (0.03, 0.05, 0.10)]
    started = time.perf_counter()
    for scenario in scenarios:
        for behaviour in BEHAVIOURS:
            record(simulate(scenario, behaviour))
    out['runs'] = time.perf_counter() - started
out['digest'] = digest.hexdigest()[:16]
print(json.dumps(out))
"""


def run(tree: str, which: str, arenas: int, kernels: str) -> dict:
    """Run one workload in a fresh process on ``tree``; return its timings."""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree))
    if kernels:
        env['CONSENSUS_KERNELS'] = kernels
    done = subprocess.run([sys.executable, '-c', WORKLOAD, which, str(arenas)], env=env,
                          check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> int:
    """Run the comparison and print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--tree', action='append', required=True,
                        help='a checkout of the package (give two, or more)')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--arenas', type=int, default=3,
                        help="arenas of the study's workload (default: %(default)s)")
    parser.add_argument('--kernels', default='',
                        help="CONSENSUS_KERNELS for every run (default: the environment's)")
    parser.add_argument('--only', choices=('six', 'study'), help='one workload only')
    args = parser.parse_args()
    workloads = [args.only] if args.only else ['six', 'study']
    times = {(t, w): [] for t in args.tree for w in workloads}
    digests = {}
    for _ in range(args.repeats):
        for which in workloads:
            for tree in args.tree:
                got = run(tree, which, args.arenas, args.kernels)
                digests.setdefault((tree, which), set()).add(got.pop('digest'))
                times[tree, which].append(got)
    kernels = args.kernels or os.environ.get('CONSENSUS_KERNELS', 'auto')
    print(f'medians of {args.repeats}, kernels {kernels}; ratio = first tree / each tree')
    print(f'{"workload":32s}' + ''.join(f'{t[-24:]:>26s}' for t in args.tree) + '   ratio')
    for which in workloads:
        for key in times[args.tree[0], which][0]:
            medians = [statistics.median(r[key] for r in times[t, which]) for t in args.tree]
            label = f'{which}: {key}' if which == 'six' else \
                f'study: {args.arenas} arenas x 3 fractions x 4 behaviours'
            # Each repeat ran the trees one right after the other: the median of
            # their paired ratios is less swayed by the machine's drifting load.
            paired = [statistics.median(a[key] / b[key] for a, b in
                                        zip(times[args.tree[0], which], times[t, which]))
                      for t in args.tree[1:]]
            print(f'{label:32s}' + ''.join(f'{m:24.3f} s' for m in medians)
                  + ''.join(f'  {medians[0] / m:5.2f} (paired {r:4.2f})'
                            for m, r in zip(medians[1:], paired)))
        same = len({d for t in args.tree for d in digests[t, which]}) == 1
        print(f'{"":32s}results {"identical" if same else "DIFFER"} across the trees: '
              + ', '.join(sorted({d for t in args.tree for d in digests[t, which]})))
    return 0


if __name__ == '__main__':
    sys.exit(main())
