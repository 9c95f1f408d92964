"""
Many arenas as one array problem against the same runs one by one (a benchmark, not a test).

Takes the study's arenas (``--arenas`` seeds from ``--seed`` x the zone
fractions), and for each behaviour and each batch size B of ``--sizes``
runs them as the study would without batches (each alone on the per-agent
path, ``batch.simulate``) and in batches of B (``vectorised.simulate_many``),
early stop as the study runs them, side by side: the two ways alternate
batch by batch, their order swapped every other batch, ``--repeats`` times.
Prints per behaviour and B the total seconds of each way (medians over the
repeats), the median over the repeats of the paired ratio, and whether every
run was the same to the bit (states, modes, heard counts, outcome).

``--parts`` then times the parts of one batch of the largest B per behaviour
(wall-clock wrappers, lighter than cProfile): the arenas' own work, arena by
arena (zone tests, the contact rule and log), the laser (all arenas' scans
in one call, or one arena's once it is alone), and the array work shared by
the batch (the contact screen, the transitions, the avoidance, the rest of
the step).  ``--sizes`` empty skips the comparison.
Compilation is not in these times (a warm-up run first).  Usage::

    .venv/bin/python bench/bench_many.py [--arenas 8] [--sizes 1,4,8,24]
        [--behaviours B,...] [--repeats 3] [--parts]
"""

import argparse
import collections
import contextlib
import statistics
import sys
import time

from consensus_agent.scenario_loader import scenario_from_dict
from consensus_sim import contacts, culling, vectorised
from consensus_sim.batch import simulate
from consensus_sim.study import DEFAULT_BEHAVIOURS, DEFAULT_ZONES
from consensus_sim.study_runs import resolve, Task
import numpy as np


def arenas(count: int, seed: int, zones):
    """Return the study's arenas of ``count`` seeds from ``seed`` at each fraction."""
    out = []
    for s in range(seed, seed + count):
        for fraction in zones:
            run = resolve(Task(s, fraction, 'backtracking'))
            out.append(scenario_from_dict(run.scenario, run.scenario['name']))
    return out


def same(a, b) -> bool:
    """Return True when two runs are the same to the bit."""
    return (a.states.shape == b.states.shape and np.array_equal(a.states, b.states)
            and np.array_equal(a.modes, b.modes) and np.array_equal(a.heard, b.heard)
            and a.outcome == b.outcome)


def timed(fn):
    """Return (seconds, result) of ``fn()``."""
    started = time.perf_counter()
    got = fn()
    return time.perf_counter() - started, got


def compare(scenarios, behaviour: str, size: int, repeats: int):
    """Return (one-by-one seconds, batched seconds, paired ratios, all the same)."""
    batches = [scenarios[k:k + size] for k in range(0, len(scenarios), size)]
    alone_s, many_s, ratios, identical = [], [], [], True
    for repeat in range(repeats):
        total = [0.0, 0.0]
        for k, batch in enumerate(batches):
            ways = [lambda b=batch: [simulate(s, behaviour) for s in b],
                    lambda b=batch: vectorised.simulate_many(b, behaviour)]
            got = [None, None]
            for w in ((0, 1) if (repeat + k) % 2 == 0 else (1, 0)):
                seconds, got[w] = timed(ways[w])
                total[w] += seconds
            identical &= all(same(a, b) for a, b in zip(*got))
        alone_s.append(total[0])
        many_s.append(total[1])
        ratios.append(total[0] / total[1])
    return statistics.median(alone_s), statistics.median(many_s), statistics.median(ratios), \
        identical


PARTS = (('polygon tests: zones (per arena)', 'zones', None),
         ('laser casts (joined)', vectorised._JointLaser, 'cast'),
         ('laser casts (one arena left)', culling.SubsetLaser, 'scan'),
         ('contact screen (shared)', vectorised._ContactScreen, 'flagged'),
         ('contact rule (per arena)', vectorised, 'resolve_step'),
         ('contact log (per arena)', contacts.ContactLog, 'update'),
         ('transitions (shared)', vectorised, 'next_modes'),
         ('avoidance (shared)', vectorised, 'avoid_many'))


@contextlib.contextmanager
def timed_parts(totals, zone_sets):
    """Wrap each part's function with a timer adding to ``totals[part]``."""
    saved = []

    def wrap(owner, name, part):
        original = getattr(owner, name)

        def wrapper(*args, _original=original, **kwargs):
            started = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                totals[part] += time.perf_counter() - started
        saved.append((owner, name, original))
        setattr(owner, name, wrapper)

    for part, owner, name in PARTS:
        if owner == 'zones':
            for zone_set in zone_sets:
                wrap(zone_set, 'contains', part)
        else:
            wrap(owner, name, part)
    try:
        yield
    finally:
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)


def parts(scenarios, behaviour: str):
    """Print where one batch's time goes, by part."""
    totals = collections.defaultdict(float)
    classes = {type(vectorised.World(s).zone_set) for s in scenarios}
    with timed_parts(totals, classes):
        whole, results = timed(lambda: vectorised.simulate_many(scenarios, behaviour))
    steps = sum(r.steps for r in results)
    print(f'  {behaviour}: one batch of {len(scenarios)} arenas, {steps} arena-steps, '
          f'{whole:.2f} s ({1e6 * whole / steps:.0f} us per arena-step)')
    for part, _, _ in PARTS:
        print(f'    {part:30s} {totals[part]:7.2f} s {100.0 * totals[part] / whole:5.1f} %')
    rest = whole - sum(totals.values())
    print(f'    {"the rest of the step (shared)":30s} {rest:7.2f} s {100.0 * rest / whole:5.1f} %')


def main() -> int:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--arenas', type=int, default=8, help='seeds (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='first seed (default: 0)')
    parser.add_argument('--sizes', default='1,4,8,24',
                        help='batch sizes, comma-separated (default: %(default)s)')
    parser.add_argument('--behaviours', default=','.join(DEFAULT_BEHAVIOURS))
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--parts', action='store_true',
                        help='time the parts of one batch of the largest size per behaviour')
    args = parser.parse_args()
    scenarios = arenas(args.arenas, args.seed, DEFAULT_ZONES)
    sizes = [int(x) for x in args.sizes.split(',') if x]
    behaviours = args.behaviours.split(',')
    vectorised.simulate_many(scenarios[:2], 'history_backtrack', steps=50)     # warm-up
    simulate(scenarios[0], 'history_backtrack', steps=50)
    print(f'{len(scenarios)} study arenas ({args.arenas} seeds x {len(DEFAULT_ZONES)} '
          f'fractions), early stop; {args.repeats} repeats, medians')
    print(f'{"behaviour":18s}{"B":>4s}{"one by one":>14s}{"batched":>12s}{"paired ratio":>14s}'
          '  runs')
    for behaviour in behaviours:
        for size in sizes:
            alone, many, ratio, identical = compare(scenarios, behaviour, size, args.repeats)
            print(f'{behaviour:18s}{size:4d}{alone:12.2f} s{many:10.2f} s{ratio:14.2f}  '
                  f'{"identical" if identical else "DIFFER"}', flush=True)
    if args.parts:
        print("where a batch's time goes:")
        for behaviour in behaviours:
            parts(scenarios[:max(sizes, default=len(scenarios))], behaviour)
    return 0


if __name__ == '__main__':
    sys.exit(main())
