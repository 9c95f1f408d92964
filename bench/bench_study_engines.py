"""
Benchmark the study's engines side by side: a local Dask cluster against the local pool.

The same study (``--runs`` arenas per zone fraction x the behaviours) runs on
the local pool of ``--workers`` processes and on a Dask ``LocalCluster`` of
``--workers`` worker processes of one thread each, ``--repeats`` times,
alternating which goes first, each time in a fresh output directory (nothing
resumed) and, for Dask, on a freshly started cluster.  Prints per repeat and
as medians: the local pool's wall time, the Dask study's wall time, the
cluster's start-up and shut-down, and the ratio Dask / local (the engine's
overhead) without and with start-up, and the CPU time each used in all
(this process and every process it started, start-up and shut-down
included: less sensitive than wall time to other loads on the machine).
Checks that both engines give the same
rows (timing aside).  Prints the load average before and after: another load
on the cores slows either engine.  A benchmark, not a test.  Usage::

    .venv/bin/python bench/bench_study_engines.py [--workers N] [--runs N] [--repeats N]
        [--batch N] [--zones F,...] [--behaviours B,...] [--steps N] [--dask-workers quiet]
        [--dask-preload]

``--dask-preload`` starts the Dask workers with the simulator's preload
(``consensus_sim.dask_worker``: the simulator imported and its kernels loaded
when a worker starts), so that work moves from the study into the start-up.
"""

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time

from consensus_sim.engines import DaskEngine, import_distributed, LocalEngine
from consensus_sim.study import (auto_batch, DEFAULT_BEHAVIOURS, DEFAULT_ZONES, MANY_BATCH,
                                 MANY_TASKS_PER_WORKER, run_study)
from consensus_sim.study import without_timing

#: ``--dask-workers quiet``: the worker settings of the docs (docs/study.md).
QUIET = {'distributed.worker.profile.enabled': False,
         'distributed.admin.tick.interval': '1s',
         'distributed.admin.system-monitor.interval': '2s',
         'distributed.worker.memory.monitor-interval': '1s'}


def _cpu() -> float:
    """Return the CPU seconds of this process and of its children that have ended."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    ended = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + ended.ru_utime + ended.ru_stime


def _study(out, engine, args, zones, behaviours):
    started = time.perf_counter()
    rows, facts = run_study(out, runs=args.runs, zones=zones, behaviours=behaviours,
                            seed=args.seed, steps=args.steps, progress=None, engine=engine,
                            batch=args.batch)
    return time.perf_counter() - started, rows, facts


def _local(args, zones, behaviours):
    cpu = _cpu()
    with tempfile.TemporaryDirectory() as out:
        wall, rows, facts = _study(out, LocalEngine(args.workers), args, zones, behaviours)
    return {'wall': wall, 'rows': rows, 'batch': facts['batch'], 'cpu': _cpu() - cpu}


def _dask(args, zones, behaviours):
    import dask

    distributed = import_distributed()
    cpu = _cpu()
    started = time.perf_counter()
    settings = dict(QUIET) if args.dask_workers == 'quiet' else {}
    environ = dict(os.environ)      # the nanny writes its pre-spawn-environ into it
    with dask.config.set(settings):
        preload = ['consensus_sim.dask_worker'] if args.dask_preload else []
        cluster = distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                           processes=True, dashboard_address=None,
                                           host='127.0.0.1', preload=preload)
    client = distributed.Client(cluster, set_as_default=False)
    client.wait_for_workers(args.workers, timeout=120)
    startup = time.perf_counter() - started
    try:
        with tempfile.TemporaryDirectory() as out:
            wall, rows, facts = _study(out, DaskEngine(client=client), args, zones, behaviours)
    finally:
        stopping = time.perf_counter()
        client.close()
        cluster.close()
        shutdown = time.perf_counter() - stopping
        os.environ.clear()
        os.environ.update(environ)
    return {'wall': wall, 'rows': rows, 'startup': startup, 'shutdown': shutdown,
            'batch': facts['batch'], 'cpu': _cpu() - cpu}


def main() -> int:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--workers', type=int, default=2,
                        help='processes of either engine (default: %(default)s)')
    parser.add_argument('--runs', type=int, default=5,
                        help='arenas per zone fraction (default: %(default)s)')
    parser.add_argument('--repeats', type=int, default=3, help='(default: %(default)s)')
    parser.add_argument('--batch', type=int, default=None,
                        help="runs per engine task (default: the study's choice)")
    parser.add_argument('--zones', default=','.join(f'{z:g}' for z in DEFAULT_ZONES),
                        help='zone fractions (default: %(default)s)')
    parser.add_argument('--behaviours', default=','.join(DEFAULT_BEHAVIOURS),
                        help='behaviours (default: %(default)s)')
    parser.add_argument('--steps', type=int, default=None,
                        help="steps of a run at most (default: the arenas' step_max)")
    parser.add_argument('--seed', type=int, default=0, help='first arena seed')
    parser.add_argument('--dask-workers', choices=('default', 'quiet'), default='default',
                        help="Dask's settings for its workers (default), or quieter ones: "
                             'no statistical profiler, event-loop ticks and monitors every '
                             'second or so (fewer wake-ups that take the GIL from the runs)')
    parser.add_argument('--dask-preload', action='store_true',
                        help='start the Dask workers with consensus_sim.dask_worker '
                             '(the simulator warmed up before the study)')
    args = parser.parse_args()
    zones = [float(z) for z in args.zones.split(',')]
    behaviours = args.behaviours.split(',')
    total = args.runs * len(zones) * len(behaviours)
    batch = args.batch or auto_batch(total, args.workers, MANY_BATCH, MANY_TASKS_PER_WORKER)
    load_before = os.getloadavg()
    print(f'{total} runs ({args.runs} arenas x {len(zones)} fractions x {len(behaviours)} '
          f'behaviours), {args.workers} processes each, {batch} runs per task, '
          f'{args.repeats} repeats, Dask worker settings: {args.dask_workers}'
          f'{", preloaded" if args.dask_preload else ""}')
    print('repeat | first | local pool [s] | dask study [s] | dask start-up [s] '
          '| dask shut-down [s] | dask / local | with start-up | CPU local [s] | CPU dask [s] '
          '| CPU dask / local')
    local, dask, same = [], [], True
    for k in range(args.repeats):
        order = ('local', 'dask') if k % 2 == 0 else ('dask', 'local')
        got = {}
        for name in order:
            got[name] = (_local if name == 'local' else _dask)(args, zones, behaviours)
        a, b = got['local'], got['dask']
        same = same and [without_timing(r) for r in a['rows']] == \
            [without_timing(r) for r in b['rows']]
        local.append(a)
        dask.append(b)
        print(f'{k + 1} | {order[0]} | {a["wall"]:.2f} | {b["wall"]:.2f} | '
              f'{b["startup"]:.2f} | {b["shutdown"]:.2f} | {b["wall"] / a["wall"]:.3f} | '
              f'{(b["wall"] + b["startup"]) / a["wall"]:.3f} | {a["cpu"]:.1f} | '
              f'{b["cpu"]:.1f} | {b["cpu"] / a["cpu"]:.3f}')
    med_local = statistics.median(r['wall'] for r in local)
    med_dask = statistics.median(r['wall'] for r in dask)
    med_start = statistics.median(r['startup'] for r in dask)
    med_stop = statistics.median(r['shutdown'] for r in dask)
    cpu_local = statistics.median(r['cpu'] for r in local)
    cpu_dask = statistics.median(r['cpu'] for r in dask)
    print(f'median | | {med_local:.2f} | {med_dask:.2f} | {med_start:.2f} | {med_stop:.2f} | '
          f'{med_dask / med_local:.3f} | {(med_dask + med_start) / med_local:.3f} | '
          f'{cpu_local:.1f} | {cpu_dask:.1f} | {cpu_dask / cpu_local:.3f}')
    ratios = sorted(b['wall'] / a['wall'] for a, b in zip(local, dask))
    print(f'dask / local per repeat: median {statistics.median(ratios):.3f}, '
          f'min {ratios[0]:.3f}, max {ratios[-1]:.3f}')
    for name, got in (('local pool', local), ('dask', dask)):
        sim = statistics.median(sum(r['wall_s'] for r in g['rows']) for g in got)
        idle = statistics.median(g['wall'] * args.workers / sum(r['wall_s'] for r in g['rows'])
                                 - 1.0 for g in got)
        print(f'{name}: simulation per run, in the worker (median over repeats of the mean): '
              f'{sim / total:.3f} s; wall x workers over the simulation time, less 1 (the '
              f"workers' time outside the runs, start-up excluded): {100.0 * idle:.1f} %")
    print(f'rows identical on both engines (timing aside): {same}')
    load_after = os.getloadavg()
    print(f'machine: {os.cpu_count()} cores; load average {load_before[0]:.2f} before, '
          f'{load_after[0]:.2f} after')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
