"""
Where a batch run's time goes, by part of the step (a benchmark, not a test).

Wraps the parts of a step with wall-clock timers (lighter than cProfile,
which inflates Python calls against numpy and compiled code) and runs one
scenario with each kernel choice (:mod:`consensus_agent.compiled`), side by
side, ``--repeats`` times; prints the medians of each part's seconds and its
share of the run:

* broadcasts: the zone test and the deliveries (``AgentGroup.deliver``);
* agents: the agents' core steps (``Agent.step``), and within them the
  simulated scans, cast when an agent reads one (``SubsetLaser.scan``,
  ``kernels.cast_scan``), and the avoidance rules (``avoid``,
  ``rear_blocked``);
* bases: the bases' step with the contact rule (``Bases.apply``);
* the rest: the loop, the records, the early-stop test.

Usage::

    .venv/bin/python bench/bench_profile.py [--scenario NAME | --arena SEED,FRACTION]
        [--behaviour B] [--steps N] [--repeats N]
"""

import argparse
import collections
import contextlib
import os
import statistics
import sys
import time

from consensus_agent import avoidance, behaviours
from consensus_agent import compiled
from consensus_agent.group import AgentGroup
from consensus_agent.scenario_loader import load_scenario
from consensus_sim import kernels
from consensus_sim.bases import Bases
from consensus_sim.batch import simulate
from consensus_sim.culling import SubsetLaser
from consensus_sim.generator import generated_scenario

PARTS = (('laser', SubsetLaser, 'scan'), ('laser', kernels, 'cast_scan'),
         ('broadcasts', AgentGroup, 'deliver'),
         ('agents', behaviours.Agent, 'step'), ('bases', Bases, 'apply'),
         ('avoidance', behaviours, 'avoid'), ('avoidance', behaviours, 'rear_blocked'))


@contextlib.contextmanager
def timed_parts(totals):
    """Wrap each part's function with a timer adding to ``totals[part]``."""
    saved = []
    for part, owner, name in PARTS:
        original = getattr(owner, name)

        def wrapper(*args, _original=original, _part=part, **kwargs):
            started = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                totals[_part] += time.perf_counter() - started
        saved.append((owner, name, original))
        setattr(owner, name, wrapper)
    try:
        yield
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)


def main() -> int:
    """Run the benchmark and print the shares."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--scenario', default='paper_set1_5pct')
    parser.add_argument('--arena', default='', help='SEED,FRACTION of a generated arena instead')
    parser.add_argument('--behaviour', default='history_backtrack')
    parser.add_argument('--steps', type=int, default=800)
    parser.add_argument('--repeats', type=int, default=5)
    args = parser.parse_args()
    if args.arena:
        seed, fraction = args.arena.split(',')
        scenario = generated_scenario(int(seed), float(fraction))
    else:
        scenario = load_scenario(args.scenario)
    choices = ['numpy'] + (['numba'] if compiled.compiled_available() else [])
    results = {c: collections.defaultdict(list) for c in choices}
    assert avoidance.avoid is behaviours.avoid      # the agent calls what is wrapped
    for _ in range(args.repeats):
        for choice in choices:
            os.environ[compiled.ENV] = choice
            totals = collections.defaultdict(float)
            with timed_parts(totals):
                started = time.perf_counter()
                simulate(scenario, args.behaviour, steps=args.steps, early_stop=False)
                wall = time.perf_counter() - started
            totals['run'] = wall
            for part, seconds in totals.items():
                results[choice][part].append(seconds)
    print(f'{scenario.name}, {scenario.n} agents, {args.behaviour}, {args.steps} steps; '
          f'medians of {args.repeats}')
    parts = ['broadcasts', 'agents', 'laser', 'avoidance', 'bases']
    inside = ('laser', 'avoidance')         # timed within the agents' steps
    print(f'{"part":34s}' + ''.join(f'{c:>18s}' for c in choices))
    for part in parts + ['rest', 'run']:
        cells = []
        for choice in choices:
            got = results[choice]
            if part == 'rest':
                rest = [w - sum(got[p][k] for p in parts if p not in inside)
                        for k, w in enumerate(got['run'])]
                seconds = statistics.median(rest)
            else:
                seconds = statistics.median(got[part])
            share = seconds / statistics.median(got['run'])
            cells.append(f'{seconds:8.3f} s {100 * share:5.1f} %')
        label = {'avoidance': '  of which avoidance (in agents)',
                 'laser': '  of which the laser (in agents)',
                 'run': 'the whole run'}.get(part, part)
        print(f'{label:34s}' + ''.join(f'{c:>18s}' for c in cells))
    os.environ.pop(compiled.ENV, None)
    return 0


if __name__ == '__main__':
    sys.exit(main())
