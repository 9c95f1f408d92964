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
side.  Usage::

    .venv/bin/python bench/bench_study.py [--runs N] [--jobs N] [--zones F,...]
        [--kernels numpy,numba] [--repeats N]
"""

import argparse
import os
import statistics
import sys
import tempfile
import time

from consensus_sim.study import DEFAULT_BEHAVIOURS, DEFAULT_ZONES, run_study

TARGET_RUNS = 200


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
    args = parser.parse_args()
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
