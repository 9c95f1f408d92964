"""
One run of a study: its arena resolved, its key, its result row.

A :class:`Task` names a run: an arena seed, a zone fraction, a behaviour and
a sweep :class:`~consensus_sim.sweep.Variant`.  :func:`resolve` turns it into a
:class:`Run`: the complete scenario mapping the run simulates (generated,
then the variant's fields set, then validated) and the run's **key**, a hash
of that mapping, the behaviour, the seed, the steps and the code version
(:func:`code_version`).  :func:`execute` simulates a run and returns its row;
it runs wherever an engine puts it (a local process, a Dask worker) and only
returns the row: the client writes it.  Two runs with the same key give the
same row, timing columns aside, on any engine.

The **code version** is a hash of the source of every module of this package
that a run executes: the import closure of this module within
``consensus_agent`` and ``consensus_sim`` (found by reading the import
statements, function-level ones included), so an edit to the simulator, the
behaviours or the generator changes every key, and an edit to the report or
the figures changes none.

**Lower bound** of a successful run's consensus time: see
:func:`lower_bound` and :mod:`consensus_sim.study`.
"""

import ast
from dataclasses import dataclass
import functools
import hashlib
import json
import math
import os
from pathlib import Path
import platform
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from consensus_agent.scenario import Scenario
from consensus_agent.scenario_loader import scenario_from_dict, zone_fraction
from consensus_sim import kernels
from consensus_sim.generator import generate, GeneratorOptions, scenario_name
from consensus_sim.large import large_scenario_dict
from consensus_sim.paths import batch_groups, simulate_auto, simulate_batch
from consensus_sim.sweep import apply_sets, Variant
import numpy as np

#: Packages whose modules count toward the code version.
PACKAGES = ('consensus_agent', 'consensus_sim')
#: Timing columns: they differ from run to run of the same key.
TIMING_COLUMNS = ('wall_s',)


@dataclass(frozen=True)
class Task:
    """One run of a study: a behaviour on the arena of a seed at a zone fraction."""

    seed: int
    zones: float
    behaviour: str
    variant: Variant = Variant()

    @property
    def scenario(self) -> str:
        """Return the arena's scenario name."""
        if self.variant.robots is not None:
            return large_name(self.variant.robots, self.seed, self.zones)
        return scenario_name(self.seed, self.zones)

    @property
    def label(self) -> Tuple:
        """Return (scenario, behaviour, variant): what names the run in a study."""
        return (self.scenario, self.behaviour, self.variant)


@dataclass(frozen=True)
class Run:
    """A task resolved: the scenario mapping it simulates, its steps and its key."""

    task: Task
    scenario: Dict[str, Any]
    steps: Optional[int]
    key: str


def large_name(robots: int, seed: int, fraction: float) -> str:
    """Return the name ``consensus-batch generate --robots`` gives a large arena."""
    return 'large_%d_s%d_z%04d' % (robots, seed, round(fraction * 1e4))


# --------------------------------------------------------------------------- provenance


def _module_file(name: str, root: Path) -> Optional[Path]:
    path = root.joinpath(*name.split('.'))
    if path.with_suffix('.py').is_file():
        return path.with_suffix('.py')
    if (path / '__init__.py').is_file():
        return path / '__init__.py'
    return None


def _imported_names(path: Path, module: str) -> set:
    tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(parent + ([base] if base else []))
            names.add(base)
            names.update(f'{base}.{alias.name}' for alias in node.names)
    return names


def source_closure(root_module: str = __name__) -> Dict[str, Path]:
    """
    Return {module: file} of ``root_module`` and every package module it imports.

    Only modules of :data:`PACKAGES` count; a module's packages count too.
    """
    root = Path(__file__).resolve().parent.parent
    found: Dict[str, Path] = {}
    todo = [root_module]
    while todo:
        name = todo.pop()
        parts = name.split('.')
        for k in range(1, len(parts) + 1):
            candidate = '.'.join(parts[:k])
            if candidate in found or parts[0] not in PACKAGES:
                continue
            path = _module_file(candidate, root)
            if path is None:
                continue
            found[candidate] = path
            todo.extend(_imported_names(path, candidate))
    return found


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """Return the hash of the source a run executes (see the module docstring), 16 hex."""
    digest = hashlib.sha256()
    for name, path in sorted(source_closure().items()):
        digest.update(name.encode() + b'\0' + path.read_bytes() + b'\0')
    return digest.hexdigest()[:16]


def _cpu_name() -> str:
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as handle:
            for line in handle:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or 'unknown'


@functools.lru_cache(maxsize=1)
def environment() -> Dict[str, str]:
    """
    Return where a run's numbers come from besides the code: Python, numpy, the CPU.

    ``kernels`` says whether the compiled kernels ran (:mod:`consensus_agent.compiled`,
    equal to the bit to numpy) or numpy alone: it changes the timing, not the rows.
    """
    return {'python': platform.python_version(), 'numpy': np.__version__,
            'kernels': kernels.describe(),
            'cpu': _cpu_name(), 'machine': platform.machine(), 'system': platform.system(),
            'cores': str(os.cpu_count() or 1)}


def run_key(scenario: Dict[str, Any], behaviour: str, seed: int, steps: Optional[int],
            code: Optional[str] = None) -> str:
    """Return the key of a run: a hash of its resolved scenario, behaviour, seed, steps, code."""
    material = {'scenario': scenario, 'behaviour': behaviour, 'seed': int(seed),
                'steps': steps, 'code': code_version() if code is None else code}
    text = json.dumps(material, sort_keys=True, separators=(',', ':'), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


# --------------------------------------------------------------------------- resolving


def arena_mapping(seed: int, zones: float, options: GeneratorOptions = GeneratorOptions(),
                  robots: Optional[int] = None) -> Dict[str, Any]:
    """Return the scenario mapping of an arena, as ``consensus-batch generate`` makes it."""
    if robots is None:
        return generate(seed, zones, options)
    data = large_scenario_dict(robots, seed, zone_fraction=zones, obstacles=options.obstacles,
                               step_max=options.step_max,
                               name=large_name(robots, seed, zones))
    data.setdefault('run', {})['seed'] = int(seed)
    return data


@functools.lru_cache(maxsize=64)
def _arena_json(seed: int, zones: float, options: GeneratorOptions,
                robots: Optional[int]) -> str:
    return json.dumps(arena_mapping(seed, zones, options, robots))


def resolve(task: Task, options: GeneratorOptions = GeneratorOptions(),
            steps: Optional[int] = None) -> Run:
    """
    Return the :class:`Run` of ``task``: its complete, validated scenario and its key.

    Raises :class:`~consensus_agent.scenario_loader.ScenarioError` when the
    variant's fields make the arena invalid.
    """
    data = json.loads(_arena_json(task.seed, task.zones, options, task.variant.robots))
    if task.variant.sets:
        data = apply_sets(data, task.variant)
        scenario_from_dict(data, data['name'])
    effective = int(steps) if steps is not None else int(data['consensus']['step_max'])
    return Run(task, data, steps, run_key(data, task.behaviour, task.seed, effective))


# --------------------------------------------------------------------------- lower bound


def min_travel_time(distance: float, v_max: float, accel: float,
                    decel: Optional[float] = None) -> float:
    """
    Return the least time to drive ``distance`` in a straight line from rest.

    Speed at most ``v_max``, speeding up with at most ``accel``; with ``decel``
    the drive ends at rest, braking with at most ``decel`` (a trapezoidal
    profile, or a triangular one when the distance is too short to reach
    ``v_max``); without, it may end at any speed.
    """
    if distance <= 0.0:
        return 0.0
    d_up = v_max * v_max / (2.0 * accel)
    if decel is None:
        if distance <= d_up:
            return math.sqrt(2.0 * distance / accel)
        return v_max / accel + (distance - d_up) / v_max
    d_down = v_max * v_max / (2.0 * decel)
    if distance <= d_up + d_down:
        peak = math.sqrt(2.0 * distance * accel * decel / (accel + decel))
        return peak / accel + peak / decel
    return v_max / accel + v_max / decel + (distance - d_up - d_down) / v_max


def lower_bound(scenario: Scenario, final_xy: np.ndarray) -> float:
    """
    Return the lower bound (s) of the consensus time of a run that ends at ``final_xy``.

    ``final_xy`` is (n, 2): where each agent rests in the consensus; the bound
    is ``step_min * T`` plus the least time the farthest agent needs to drive
    straight from its start to there, from rest to rest.
    """
    m = scenario.motion
    start = np.array([(r.x, r.y) for r in scenario.robots], dtype=float)
    far = float(np.max(np.hypot(*(np.asarray(final_xy, dtype=float) - start).T)))
    return scenario.consensus.step_min * scenario.step_s + min_travel_time(
        far, m.v_max, m.accel, m.decel)


# --------------------------------------------------------------------------- rows


def identity(run: Run) -> Dict[str, Any]:
    """Return the columns that name a run (the same in its result and its failure row)."""
    t = run.task
    return {'scenario': t.scenario, 'seed': t.seed, 'zones': t.zones,
            'robots': len(run.scenario['robots']['start']), 'behaviour': t.behaviour,
            'sets': t.variant.columns(), 'variant': t.variant.label(), 'key': run.key}


def failure_row(run: Run, error: str) -> Dict[str, Any]:
    """Return the row of a run that gave no result (``error`` says why)."""
    row = identity(run)
    row.update({'success': False, 'reached': False, 'false_consensus': False,
                'error': error, 'code': code_version()})
    return row


@functools.lru_cache(maxsize=4)
def _scenario(text: str) -> Tuple[Scenario, float]:
    data = json.loads(text)
    scenario = scenario_from_dict(data, data['name'])
    return scenario, zone_fraction(scenario)


def execute(run: Run) -> Dict[str, Any]:
    """
    Simulate ``run`` and return its result row (see ``consensus_sim.study.RUN_COLUMNS``).

    A run that raises becomes a failure row naming the exception; the row
    carries the code version and the environment of the process that ran it.
    """
    started = time.perf_counter()
    try:
        scenario, measured = _scenario(json.dumps(run.scenario, sort_keys=True))
        result = simulate_auto(scenario, run.task.behaviour, steps=run.steps)
    except Exception as exc:    # noqa: B902 - any error of a run is that run's result
        return _failed(run, exc, time.perf_counter() - started)
    return result_row(run, scenario, measured, result, time.perf_counter() - started)


def _failed(run: Run, exc: BaseException, wall: float) -> Dict[str, Any]:
    row = failure_row(run, f'{type(exc).__name__}: {exc}')
    row.update({'wall_s': round(wall, 4), 'env': environment()})
    return row


def result_row(run: Run, scenario: Scenario, measured: float, result,
               wall: float) -> Dict[str, Any]:
    """Return the row of ``run`` from its ``result`` (``wall``: its seconds of simulation)."""
    o = result.outcome
    success = bool(o.reached and not o.false_consensus)
    bound = lower_bound(scenario, result.states[-1, :, 0:2]) if o.reached else None
    row = identity(run)
    row.update({
        'zone_fraction': round(measured, 6), 'success': success, 'reached': bool(o.reached),
        'false_consensus': bool(o.false_consensus), 'time_s': o.time_s, 'steps': o.step,
        'steps_run': o.steps_run,
        'lower_bound_s': None if bound is None else round(bound, 6),
        'time_ratio': None if bound is None or bound <= 0 else round(o.time_s / bound, 6),
        'backtracks': int(sum(o.backtracks)), 'backtracks_max': int(max(o.backtracks)),
        'collisions': int(o.collisions),
        'contacts_robot': int(o.contacts['by_kind']['robot']),
        'contacts_obstacle': int(o.contacts['by_kind']['obstacle']),
        'contacts_wall': int(o.contacts['by_kind']['wall']),
        'contacts_by_state': ','.join('%s=%d' % item
                                      for item in o.contacts['by_state'].items()),
        'disconnected_s': round(float(sum(o.disconnected_s)), 6), 'error': None,
        'wall_s': round(wall, 4), 'code': code_version(), 'env': environment(),
    })
    return row


def execute_many(runs: Sequence[Run]) -> List[Dict[str, Any]]:
    """
    Execute ``runs`` (one engine task) and return their rows, in their order.

    The runs that one array problem can step (:func:`consensus_sim.paths.batch_groups`:
    one behaviour, one step count, arenas that share the agents' settings)
    are simulated together by :func:`consensus_sim.paths.simulate_batch`;
    each row is the one :func:`execute` gives the run alone, but for
    ``wall_s``, the group's time shared equally among its runs.  A group
    that raises is run again one run at a time, so an error is the failing
    run's row alone.
    """
    runs = list(runs)
    rows: List[Optional[Dict[str, Any]]] = [None] * len(runs)
    parsed = {}
    for k, run in enumerate(runs):
        started = time.perf_counter()
        try:
            parsed[k] = _scenario(json.dumps(run.scenario, sort_keys=True))
        except Exception as exc:    # noqa: B902 - any error of a run is that run's result
            rows[k] = _failed(run, exc, time.perf_counter() - started)
    by_steps: Dict[Optional[int], List[int]] = {}
    for k in parsed:
        by_steps.setdefault(runs[k].steps, []).append(k)
    for steps, members in by_steps.items():
        scenarios = [parsed[k][0] for k in members]
        behaviours = [runs[k].task.behaviour for k in members]
        for group in batch_groups(scenarios, behaviours):
            chosen = [members[g] for g in group]
            if len(chosen) == 1:
                rows[chosen[0]] = execute(runs[chosen[0]])
                continue
            started = time.perf_counter()
            try:
                results = simulate_batch([parsed[k][0] for k in chosen],
                                         [runs[k].task.behaviour for k in chosen], steps=steps)
            except Exception:       # noqa: B902 - each run again alone, for its own row
                for k in chosen:
                    rows[k] = execute(runs[k])
                continue
            share = (time.perf_counter() - started) / len(chosen)
            for k, result in zip(chosen, results):
                scenario, measured = parsed[k]
                rows[k] = result_row(runs[k], scenario, measured, result, share)
    return rows


def run_task(task: Task, options: GeneratorOptions = GeneratorOptions(),
             steps: Optional[int] = None) -> Dict[str, Any]:
    """Resolve and execute one task here; return its row."""
    return execute(resolve(task, options, steps))


# The version of the code this process has loaded: hashed once its modules are imported.
code_version()

__all__ = ['code_version', 'environment', 'execute', 'execute_many', 'failure_row',
           'identity', 'large_name', 'lower_bound', 'min_travel_time', 'resolve', 'result_row',
           'Run', 'run_key', 'run_task', 'source_closure', 'Task', 'TIMING_COLUMNS']
