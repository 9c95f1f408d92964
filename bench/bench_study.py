"""
Benchmark the Monte Carlo study (a benchmark, not a test).

Times ``consensus_sim.study.run_study`` (what ``consensus-batch study`` runs)
on ``--runs`` arenas per zone fraction x the behaviours, on ``--jobs``
processes, in a fresh temporary directory (nothing is resumed), and
extrapolates to 200 arenas per fraction: the arenas are independent draws, so
the wall time grows linearly with their number (the spread of the estimate is
that of the per-arena time; the more arenas measured, the closer).  With
``--runs 200`` nothing is extrapolated.  Prints the machine's load average
before and after, since another load on the cores slows the study in
proportion.  ``--kernels numpy,numba`` times the same study with each laser
(:mod:`consensus_sim.kernels`; the rows are equal, only the time differs),
one after the other, ``--repeats`` times, and prints the medians side by
side.

``--tree A --tree B`` times the study of two checkouts of the package instead
(``git worktree add DIR REV`` makes one of an earlier commit), side by side:
each study runs in a fresh interpreter (``PYTHONPATH`` set to the tree) into a
fresh directory, the order of the trees swapped every repeat, and the time
counted is the whole process's: start-up, imports and the kernels' loading
included, and with ``--cold`` their compilation too (an empty numba cache
per study).  Prints each tree's median and the median over the pairs of the
first tree's time over the second's, and whether the two trees' rows are the
same (all columns but the key, the code version, the environment and the
time).  Usage::

    .venv/bin/python bench/bench_study.py [--runs N] [--jobs N] [--zones F,...]
        [--kernels numpy,numba] [--repeats N]
    .venv/bin/python bench/bench_study.py --tree OLD --tree . [--runs 200] [--repeats 3]
        [--cold]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from consensus_sim.study import DEFAULT_BEHAVIOURS, DEFAULT_ZONES, run_study

TARGET_RUNS = 200

#: The study of one tree, in a fresh interpreter: prints its rows' digest and count.
TREE_STUDY = r"""
import hashlib, json, sys
from consensus_sim.study import run_study
out, runs, jobs, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
zones = [float(z) for z in sys.argv[5].split(',')]
rows, facts = run_study(out, runs=runs, zones=zones, behaviours=sys.argv[6].split(','),
                        seed=seed, jobs=jobs, progress=None)
drop = ('key', 'code', 'env', 'wall_s')
rows = sorted(json.dumps({k: v for k, v in r.items() if k not in drop}, sort_keys=True)
              for r in rows)
print(json.dumps({'digest': hashlib.sha256('\n'.join(rows).encode()).hexdigest()[:16],
                  'runs': len(rows), 'failed': facts['failed'], 'batch': facts['batch'],
                  'tree': __import__('consensus_sim').__file__}))
"""


def tree_study(tree: str, args, cold: bool) -> dict:
    """Run one study of ``tree`` in a fresh process; return its wall time and digest."""
    tree = os.path.abspath(tree)
    env = dict(os.environ, PYTHONPATH=tree)
    with tempfile.TemporaryDirectory() as out, tempfile.TemporaryDirectory() as cache:
        if cold:
            env['NUMBA_CACHE_DIR'] = cache
        started = time.perf_counter()
        proc = subprocess.run([sys.executable, '-c', TREE_STUDY, os.path.join(out, 'study'),
                               str(args.runs), str(args.jobs), str(args.seed), args.zones,
                               args.behaviours], env=env, cwd=tree, text=True,
                              stdout=subprocess.PIPE, check=True)
        wall = time.perf_counter() - started
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    if not got['tree'].startswith(tree + os.sep):
        raise RuntimeError(f'the study of {tree} imported {got["tree"]}')
    got['s'] = wall
    return got


def compare_trees(args) -> int:
    """Time the studies of the two trees side by side; print medians and the paired ratio."""
    trees = args.tree
    walls = ([], [])
    digests = (set(), set())
    load_before = os.getloadavg()
    for repeat in range(args.repeats):
        order = (0, 1) if repeat % 2 == 0 else (1, 0)
        for w in order:
            got = tree_study(trees[w], args, args.cold)
            walls[w].append(got['s'])
            digests[w].add(got['digest'])
            print(f'repeat {repeat + 1}: {trees[w]}: {got["runs"]} runs ({got["failed"]} '
                  f'failed, {got["batch"]} per task) in {got["s"]:.1f} s', flush=True)
    load_after = os.getloadavg()
    ratio = statistics.median(a / b for a, b in zip(*walls))
    cache = 'cold (an empty numba cache)' if args.cold else 'the numba cache kept'
    print(f'{args.runs} arenas x {len(args.zones.split(","))} fractions x '
          f'{len(args.behaviours.split(","))} behaviours on {args.jobs} processes, '
          f'{args.repeats} repeats, {cache}')
    for w in (0, 1):
        median = statistics.median(walls[w])
        print(f'  {trees[w]}: median {median:.1f} s = {median / 60.0:.2f} min '
              f'(all: {", ".join("%.1f" % x for x in walls[w])})')
    same = digests[0] == digests[1] and len(digests[0]) == 1
    print(f'  paired ratio, first over second: {ratio:.2f}; rows '
          f'{"identical" if same else "DIFFER"}')
    print(f'machine: {os.cpu_count()} cores; load average {load_before[0]:.2f} before, '
          f'{load_after[0]:.2f} after')
    return 0 if same else 1


def main() -> int:
    """Run the benchmark and print the times."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--runs', type=int, default=10,
                        help='arenas per zone fraction to measure (default: %(default)s)')
    parser.add_argument('--jobs', type=int, default=2, help='processes (default: %(default)s)')
    parser.add_argument('--zones', default=','.join(f'{z:g}' for z in DEFAULT_ZONES),
                        help='zone fractions (default: %(default)s)')
    parser.add_argument('--behaviours', default=','.join(DEFAULT_BEHAVIOURS),
                        help='behaviours (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='first arena seed')
    parser.add_argument('--kernels', default='',
                        help='comma-separated CONSENSUS_KERNELS values to compare '
                             "(default: the environment's)")
    parser.add_argument('--repeats', type=int, default=1,
                        help='repeats of each study with --kernels (default: %(default)s)')
    parser.add_argument('--tree', action='append', default=[],
                        help='a checkout of the package (give two, to compare their studies)')
    parser.add_argument('--cold', action='store_true',
                        help='with --tree: an empty numba cache per study (compilation counted)')
    args = parser.parse_args()
    if args.tree:
        if len(args.tree) != 2:
            parser.error('give exactly two --tree')
        return compare_trees(args)
    zones = [float(z) for z in args.zones.split(',')]
    behaviours = args.behaviours.split(',')
    choices = [k for k in args.kernels.split(',') if k] or [None]
    walls = {k: [] for k in choices}
    load_before = os.getloadavg()
    for _ in range(args.repeats):
        for kernel in choices:
            if kernel is not None:
                os.environ['CONSENSUS_KERNELS'] = kernel   # read by each worker process
            with tempfile.TemporaryDirectory() as out:
                started = time.perf_counter()
                rows, facts = run_study(out, runs=args.runs, zones=zones,
                                        behaviours=behaviours, seed=args.seed, jobs=args.jobs,
                                        progress=None)
                wall = time.perf_counter() - started
            walls[kernel].append(wall)
            report(args, kernel, rows, wall, len(zones), behaviours)
    load_after = os.getloadavg()
    print(f'machine: {os.cpu_count()} cores; load average {load_before[0]:.2f} before, '
          f'{load_after[0]:.2f} after')
    if len(choices) > 1 or args.repeats > 1:
        base = statistics.median(walls[choices[0]])
        for kernel, got in walls.items():
            median = statistics.median(got)
            print(f'kernels {kernel}: median {median:.1f} s over {len(got)} studies '
                  f'({base / median:.2f}x the first)')
    return 0


def report(args, kernel, rows, wall, fractions, behaviours):
    """Print one study's times."""
    total = len(rows)
    print(f'kernels {kernel or "(environment)"}: {args.runs} arenas x {fractions} fractions x '
          f'{len(behaviours)} behaviours = {total} runs on {args.jobs} processes in '
          f'{wall:.1f} s ({wall / total:.3f} s of wall time per run)')
    for b in behaviours:
        times = [r['wall_s'] for r in rows if r['behaviour'] == b]
        print(f'  {b:18s} median {statistics.median(times):.2f} s, mean '
              f'{statistics.mean(times):.2f} s, max {max(times):.2f} s per run (one process)')
    if args.runs != TARGET_RUNS:
        scale = TARGET_RUNS / args.runs
        print(f'  extrapolated to {TARGET_RUNS} arenas per fraction ({round(total * scale)} '
              f'runs): {wall * scale:.0f} s = {wall * scale / 60.0:.1f} min')


if __name__ == '__main__':
    sys.exit(main())
