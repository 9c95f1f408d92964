"""
Benchmark the batch simulator (a benchmark, not a test).

Measures, side by side in one run:

* one six-agent run of 800 steps with lasers (no early stop), per behaviour,
  with the kernels in numpy and compiled (:mod:`consensus_agent.compiled`:
  the laser and the avoidance tests; the runs are equal to the bit, only
  their time differs);
* the same for 20 robots (a generated arena, random links), for back-tracking
  and the hybrid, on the per-agent path and on the vectorised one (which
  ``consensus-batch run`` takes there);
* the same run without lasers, to show what the ray caster costs;
* a cold start: a fresh interpreter importing the simulator and running the
  hybrid once, with numpy and with the kernel compiled from scratch (an empty
  numba cache) and loaded from its cache; and the floor under it: a fresh
  interpreter that imports nothing, numpy only, numba only, or the simulator
  and numba, and runs nothing;
* the whole ``reproduce`` (24 runs of Table 1) on all cores, with and
  without the figures.

Prints medians over repeats.  Usage::

    .venv/bin/python bench/bench_batch.py [--repeats N] [--skip-reproduce] [--cold-only]
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

from consensus_agent.scenario_loader import load_scenario
from consensus_sim import kernels
from consensus_sim.generator import generated_scenario
from consensus_sim.paths import simulate_auto

REPO = Path(__file__).resolve().parent.parent


def time_run(scenario, behaviour, lasers=True, steps=800, path='agents'):
    """Return the wall time of one full run of ``steps`` steps on ``path``."""
    started = time.perf_counter()
    result = simulate_auto(scenario, behaviour, steps=steps, early_stop=False, lasers=lasers,
                           path=path)
    elapsed = time.perf_counter() - started
    assert result.steps == steps
    return elapsed


COLD = """
import time
started = time.perf_counter()
from consensus_agent.scenario_loader import load_scenario
from consensus_sim import kernels
from consensus_sim.batch import simulate
from consensus_sim.generator import generated_scenario
simulate(load_scenario('paper_set1_5pct'), 'history_backtrack', steps=800, early_stop=False)
print(time.perf_counter() - started)
"""


#: The floor under any cold run: a fresh interpreter that imports what COLD
#: imports (numpy among them) and numba, which the kernels load at their first
#: call, and runs nothing.
IMPORTS_ONLY = COLD.split('simulate(load_scenario')[0] + 'import numba\n'


def time_cold(kernel: str, cache_dir: str, code: str = COLD) -> float:
    """Return the wall time of a fresh interpreter's import and one 800-step run."""
    env = dict(os.environ, CONSENSUS_KERNELS=kernel, NUMBA_CACHE_DIR=cache_dir)
    started = time.perf_counter()
    subprocess.run([sys.executable, '-c', code], cwd=REPO, env=env, check=True,
                   capture_output=True)
    return time.perf_counter() - started


def time_reproduce(figures: bool) -> float:
    """Return the wall time of ``consensus-batch reproduce`` in a subprocess."""
    with tempfile.TemporaryDirectory() as out:
        argv = [sys.executable, '-m', 'consensus_sim', 'reproduce', '--out', out]
        if not figures:
            argv.append('--no-figures')
        started = time.perf_counter()
        subprocess.run(argv, cwd=REPO, check=True, capture_output=True)
        return time.perf_counter() - started


def main() -> int:
    """Run the benchmark and print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--repeats', type=int, default=7, help='repeats of each run')
    parser.add_argument('--cold-only', action='store_true',
                        help='only the cold starts and the floor under them')
    parser.add_argument('--skip-reproduce', action='store_true',
                        help='only time the single runs')
    args = parser.parse_args()
    scenario = load_scenario('paper_set1_5pct')
    twenty = generated_scenario(1, 0.05, robots=20, adjacency='random')
    print(f'machine: {os.cpu_count()} cores; scenario {scenario.name} (6 agents) and '
          f'{twenty.name} ({twenty.n} agents), 800 steps')
    print(f'kernels: {kernels.describe()} available; each line names the one it ran')
    rows = []
    variants = [('numpy', True, 'agents'), ('numba', True, 'agents'),
                ('numpy', False, 'agents')]
    cases = [(scenario, b) for b in ('memoryless', 'backtracking', 'history',
                                     'history_backtrack')]
    cases += [(twenty, b) for b in ('backtracking', 'history_backtrack')]
    for case, behaviour in ([] if args.cold_only else cases):
        # 20 robots: also the vectorised path, which consensus-batch run takes there.
        chosen = variants + ([('numpy', True, 'vectorised'), ('numba', True, 'vectorised')]
                             if case is twenty else [])
        if not kernels.compiled_available():
            chosen = [v for v in chosen if v[0] != 'numba']
        times = {v: [] for v in chosen}
        for _ in range(args.repeats):           # interleaved: the machine's load hits all
            for kernel, lasers, path in chosen:
                os.environ[kernels.ENV] = kernel
                times[(kernel, lasers, path)].append(time_run(case, behaviour, lasers,
                                                              path=path))
        for (kernel, lasers, path), got in times.items():
            what = f'kernels {kernel}' if lasers else 'lasers off (kernels numpy)'
            rows.append((f'{case.n} agents, 800 steps, {behaviour}, {what}, {path} path',
                         statistics.median(got), min(got), max(got)))
    os.environ.pop(kernels.ENV, None)
    cold = {('numpy', False): [], ('numba', False): [], ('numba', True): []}
    if not kernels.compiled_available():
        cold = {('numpy', False): []}
    for _ in range(3):
        with tempfile.TemporaryDirectory() as cache:
            for kernel, warm in cold:
                if warm:
                    time_cold(kernel, cache)        # fill the cache first
                cold[(kernel, warm)].append(time_cold(kernel, cache))
    floors = {'a fresh interpreter, nothing imported': 'pass',
              'a fresh interpreter importing numpy only': 'import numpy',
              'a fresh interpreter importing numba only': 'import numba',
              'a fresh interpreter importing the simulator and numba, no run': IMPORTS_ONLY}
    floor_times = {name: [] for name in floors}
    with tempfile.TemporaryDirectory() as cache:
        for _ in range(5):
            for name, code in floors.items():
                floor_times[name].append(time_cold('numba', cache, code))
    for name, got in floor_times.items():
        rows.append((name, statistics.median(got), min(got), max(got)))
    for (kernel, warm), got in cold.items():
        what = 'numpy' if kernel == 'numpy' else \
            f'numba, {"cached" if warm else "compiled (empty cache)"}'
        rows.append((f'cold start + 800 steps hybrid, {what}',
                     statistics.median(got), min(got), max(got)))
    if not (args.skip_reproduce or args.cold_only):
        for figures in (False, True):
            times = [time_reproduce(figures) for _ in range(3)]
            rows.append((f'reproduce (24 runs), figures {"on" if figures else "off"}',
                         statistics.median(times), min(times), max(times)))
    width = max(len(r[0]) for r in rows)
    print(f'{"what":{width}s}  median s   min s   max s')
    for name, median, low, high in rows:
        print(f'{name:{width}s}  {median:8.3f}  {low:6.3f}  {high:6.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
