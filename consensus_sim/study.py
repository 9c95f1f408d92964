"""
A Monte Carlo study: behaviours on the same random arenas (``consensus-batch study``).

Arena ``k`` of a study with seed ``S`` is :func:`consensus_sim.generator.generate`
with seed ``S + k`` at each zone fraction (so one seed's arenas share robots and
obstacles across the fractions), and every behaviour runs on every arena.  A
sweep (:mod:`consensus_sim.sweep`) adds axes: scenario fields with several
values (``--set consensus.b1=5,10,20``) and robots per arena (``--robots``);
every combination runs on the same arena seeds.

**Where the runs run.**  An engine (:mod:`consensus_sim.engines`) executes
them: a local process pool by default, or a Dask cluster given a scheduler.
Whichever it is, this process alone writes the results: each finished run is
appended at once to ``runs.jsonl`` in the output directory, so an interrupted
study loses only the runs in flight.  The runs go out in tasks of up to
:data:`MANY_BATCH` runs of one behaviour and sweep combination, and a task's
runs are stepped together as one array problem where the vectorised path
mirrors them (:func:`consensus_sim.study_runs.execute_many`): each row is the
one the run gives alone, its ``wall_s`` the task's time shared equally.

**Exactly once.**  Each run has a key (:func:`consensus_sim.study_runs.run_key`):
a hash of its fully resolved scenario (the arena as generated, with the
sweep's fields set), behaviour, seed, steps and code version.  A rerun with
the same directory skips every key already there, so an interrupted study
resumes where it stopped, a study with more arenas or more sweep values
extends a smaller one, and rows of another configuration (other steps, other
generator options, other code) are never taken for this one's: they stay in
``runs.jsonl`` and are left alone.  A run whose result comes twice (a worker
that died after finishing it) is written once.  A run that gives no result,
because it raised or because it kept killing the processes that ran it, is
written as a **failure row** (``error`` says why) and the study goes on; a
rerun with ``retry_failures`` runs those again.  Every row carries the code
version and the environment (Python, numpy, CPU) of the process that ran it,
and a result computed by other code than this process's stops the study (a
cluster whose workers run another version).  Rows are the same, row for row,
whichever engine ran them; only ``wall_s`` differs.

``study.json`` keeps the settings of the last invocation, for the record.

A run **succeeds** when consensus is reached (lasting, from true positions, see
:mod:`consensus_sim.outcome`) and no agent ends in a false consensus.

**Lower bound** of a successful run's consensus time:
``step_min * T + max_i t(|p_i(0) - p_i(end)|)``, where ``p_i(0)`` is agent
i's start and ``p_i(end)`` where it rests in the consensus, and ``t(D)`` the
least time to drive a straight line of length ``D`` from rest to rest under
the speed limit ``v_max``, accelerating with at most ``a`` and braking with at
most ``d`` (obstacles, zones, other robots and turning ignored): a trapezoidal
profile, ``t = v/a + v/d + (D - v^2/2a - v^2/2d) / v``, or a triangular one,
``t = v_p/a + v_p/d`` with ``v_p = sqrt(2 D a d / (a + d))``, when ``D`` is too
short to reach ``v_max``.  Nothing moves in the first ``step_min`` steps, and
the straight line is the shortest path, so no run can beat the bound; the
ratio ``time / bound`` says how much the zones, the obstacles and the group's
own dynamics cost.  (The bound uses each agent's own resting place, not the
group's centre: an agent may rest up to about ``ccr`` short of the centre, so
a bound to the centre would not be one.)

Outputs in the directory: ``runs.jsonl`` (the results, appended), ``runs.csv``
(one row per run), ``summary.csv`` (one row per behaviour, sweep combination
and zone fraction), ``report.md``, and the figures ``success.png``,
``median_time.png`` and ``times_box.png`` (one panel per sweep combination).
"""

import csv
import json
import math
from pathlib import Path
import sys
import time
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from consensus_agent.behaviours import BEHAVIOURS, HYBRID
from consensus_agent.scenario_loader import load_scenario, ScenarioError
from consensus_sim.engines import Batchable, Engine, LocalEngine, Lost
from consensus_sim.figures import new_figure, save_png
from consensus_sim.generator import GeneratorOptions, options_dict
from consensus_sim.progress import ProgressDisplay
from consensus_sim.study_runs import (code_version, environment, execute, execute_many,
                                      failure_row, lower_bound, min_travel_time, resolve, Run,
                                      run_task, Task, TIMING_COLUMNS)
from consensus_sim.sweep import check_variants, SweepError, Variant
import numpy as np

DEFAULT_RUNS = 200
DEFAULT_ZONES = (0.03, 0.05, 0.10)
DEFAULT_BEHAVIOURS = ('backtracking', 'history', HYBRID, 'memoryless')
RESULTS_FILE = 'runs.jsonl'
SETTINGS_FILE = 'study.json'
FORMAT = 2
#: Most runs per engine task when the batch is chosen for the study and runs go one by one.
MAX_BATCH = 4
#: Most runs per engine task when a task's runs are stepped together (the default runner).
MANY_BATCH = 32
#: Engine tasks per worker at least, when the batch is chosen for the study.
TASKS_PER_WORKER = 25
#: The same when a task's runs are stepped together: fewer, larger tasks pay.
MANY_TASKS_PER_WORKER = 4

#: Columns of runs.csv; a sweep's fields come after ``robots``.
RUN_COLUMNS = ('scenario', 'seed', 'zones', 'zone_fraction', 'robots', 'behaviour', 'success',
               'reached', 'false_consensus', 'time_s', 'steps', 'steps_run', 'lower_bound_s',
               'time_ratio', 'backtracks', 'backtracks_max', 'collisions', 'contacts_robot',
               'contacts_obstacle', 'contacts_wall', 'contacts_by_state', 'disconnected_s',
               'error', 'key', 'wall_s')
#: Columns of summary.csv; a sweep's fields come after ``behaviour``.
SUMMARY_COLUMNS = ('behaviour', 'zones', 'runs', 'failed', 'successes', 'success_rate',
                   'reached', 'false_consensus', 'time_median_s', 'time_p90_s', 'ratio_median',
                   'ratio_p90', 'backtracks_mean', 'backtracks_median', 'collisions',
                   'collisions_per_run', 'contacts_median', 'contacts_p90',
                   'contacts_robot_per_run', 'contacts_obstacle_per_run',
                   'contacts_wall_per_run', 'bound_violations')

#: Colours of the behaviours in the figures (Okabe-Ito, colour-blind safe).
BEHAVIOUR_COLOURS = {'memoryless': '#999999', 'peer': '#56b4e9', 'backtracking': '#0072b2',
                     'history': '#e69f00', HYBRID: '#009e73'}
FIGURE_PX = (800, 450)
PANEL_PX = (480, 340)
FIGURE_DPI = 100


class StudyError(ValueError):
    """A study that cannot run as asked (bad settings, a sweep that does not validate)."""


def make_tasks(runs: int, zones: Sequence[float], behaviours: Sequence[str],
               seed: int = 0, variants: Sequence[Variant] = (Variant(),)) -> List[Task]:
    """Return every run of a study, arena by arena (all combinations, fractions, behaviours)."""
    return [Task(seed + k, float(z), b, v) for k in range(runs) for v in variants
            for z in zones for b in behaviours]


def auto_batch(runs: int, workers: int, most: int = MAX_BATCH,
               tasks_per_worker: int = TASKS_PER_WORKER) -> int:
    """Return runs per engine task: 1, or up to ``most`` with ``tasks_per_worker`` or more."""
    return max(1, min(most, runs // (tasks_per_worker * max(1, workers))))


def batch_order(todo: Sequence[Run]) -> List[Run]:
    """
    Return ``todo`` with the runs of each behaviour, sweep combination and step count together.

    So that consecutive runs, which go out in one engine task, can be
    stepped as one array problem; the groups keep the order in which they
    first appear, and the runs their order within a group.
    """
    first: Dict[Tuple, int] = {}
    for run in todo:
        first.setdefault((run.task.variant, run.task.behaviour, run.steps), len(first))
    return sorted(todo, key=lambda r: first[(r.task.variant, r.task.behaviour, r.steps)])


# --------------------------------------------------------------------------- the study


def settings_dict(options: GeneratorOptions, steps: Optional[int],
                  variants: Sequence[Variant] = (Variant(),)) -> Dict:
    """Return the settings of a study, as kept in study.json."""
    robots = sorted({v.robots for v in variants if v.robots is not None})
    sets: Dict[str, list] = {}
    for v in variants:
        for field, value in v.columns().items():
            if value not in sets.setdefault(field, []):
                sets[field].append(value)
    return {'format': FORMAT, 'generator': options_dict(options), 'steps': steps,
            'robots': robots or None, 'set': sets}


def load_results(out_dir: Path) -> Dict[str, Dict]:
    """Return the runs in ``out_dir``'s runs.jsonl, keyed by run key (the last row of a key)."""
    path = Path(out_dir) / RESULTS_FILE
    rows: Dict[str, Dict] = {}
    if not path.exists():
        return rows
    with path.open(encoding='utf-8') as handle:
        for line in handle:
            try:
                row = json.loads(line)
            except ValueError:
                continue        # a line cut short by an interruption: that run reruns
            if isinstance(row, dict) and isinstance(row.get('key'), str):
                rows[row['key']] = row
    return rows


def is_failure(row: Mapping) -> bool:
    """Return True for a failure row (a run that gave no result)."""
    return bool(row.get('error'))


def _verdict(row: Mapping) -> str:
    if is_failure(row):
        return f'FAILED ({row["error"]})'
    if row['success']:
        return f'consensus at {row["time_s"]:.1f} s (bound {row["lower_bound_s"]:.1f} s)'
    if row['false_consensus']:
        return 'false consensus'
    return 'no consensus'


def stderr_line(text: str) -> None:
    """Print a progress line on stderr."""
    print(text, file=sys.stderr, flush=True)


def _check(runs: int, zones: Sequence[float], behaviours: Sequence[str],
           variants: Sequence[Variant], options: GeneratorOptions) -> None:
    if runs < 1:
        raise StudyError(f'runs: expected >= 1, got {runs}')
    unknown = [b for b in behaviours if b not in BEHAVIOURS]
    if unknown or not behaviours:
        raise StudyError(f'behaviours: expected some of {", ".join(BEHAVIOURS)}, got '
                         f'{", ".join(behaviours) or "none"}')
    if not zones or any(not 0.0 < z <= 0.5 for z in zones):
        raise StudyError(f'zones: expected fractions in (0, 0.5], got {list(zones)}')
    if not variants:
        raise StudyError('variants: expected at least one combination')
    options.check()
    try:
        check_variants(variants, options.base)
    except SweepError as err:
        raise StudyError(str(err)) from None


def resolve_all(tasks: Sequence[Task], options: GeneratorOptions,
                steps: Optional[int]) -> List[Run]:
    """Resolve every task (see :func:`consensus_sim.study_runs.resolve`); errors name the run."""
    out = []
    for task in tasks:
        try:
            out.append(resolve(task, options, steps))
        except ScenarioError as err:
            what = task.variant.label() or 'the arena'
            raise StudyError(f'{task.scenario} with {what}: {err.field}: expected '
                             f'{err.expected}, got {err.got}') from None
    return out


def run_study(out_dir: Path, runs: int = DEFAULT_RUNS,
              zones: Sequence[float] = DEFAULT_ZONES,
              behaviours: Sequence[str] = DEFAULT_BEHAVIOURS, seed: int = 0, jobs: int = 1,
              steps: Optional[int] = None, options: GeneratorOptions = GeneratorOptions(),
              progress: Optional[Callable[[str], None]] = stderr_line,
              variants: Sequence[Variant] = (Variant(),), engine: Optional[Engine] = None,
              batch: Optional[int] = None, display: Optional[ProgressDisplay] = None,
              retry_failures: bool = False,
              runner: Optional[Callable[[Run], Dict]] = None) -> Tuple[List[Dict], Dict]:
    """
    Run (or resume) a study; return its rows in task order and facts about this invocation.

    ``engine`` executes the runs (default: a :class:`~consensus_sim.engines.LocalEngine`
    of ``jobs`` processes); ``batch`` runs go out per engine task (default:
    :func:`auto_batch`).  ``progress`` gets a line per finished run, ``display``
    counts them (see :mod:`consensus_sim.progress`).  ``runner`` is the function
    that executes one run where the engine puts it (default:
    :func:`consensus_sim.study_runs.execute`, with
    :func:`~consensus_sim.study_runs.execute_many` for a task's runs together, in
    tasks of up to :data:`MANY_BATCH` runs ordered by :func:`batch_order`).

    The facts: ``tasks``, ``skipped`` (finished before), ``ran``, ``failed``,
    ``wall_s``, ``jobs``, ``engine`` (where the runs ran), ``batch``, ``code``
    (the code version) and ``env`` (this process's environment).
    """
    variants = list(variants)
    _check(runs, zones, behaviours, variants, options)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    all_runs = resolve_all(make_tasks(runs, zones, behaviours, seed, variants), options, steps)
    finished = load_results(out_dir)
    mine = {r.key for r in all_runs}
    todo = [r for r in all_runs
            if r.key not in finished or (retry_failures and is_failure(finished[r.key]))]
    skipped = len(all_runs) - len(todo)
    others = len(set(finished) - mine)
    (out_dir / SETTINGS_FILE).write_text(
        json.dumps(settings_dict(options, steps, variants), indent=2) + '\n')
    say = progress or (lambda text: None)
    if skipped or others:
        say(f'{skipped} of {len(all_runs)} runs already in {out_dir / RESULTS_FILE}; '
            f'{len(todo)} to run' + (f' ({others} rows of other configurations left alone)'
                                     if others else ''))
    own_engine = engine is None
    engine = LocalEngine(jobs) if engine is None else engine
    runner = Batchable(execute, execute_many) if runner is None else runner
    if isinstance(runner, Batchable):
        todo = batch_order(todo)
    if batch is None:
        batch = auto_batch(len(todo), engine.workers, MANY_BATCH, MANY_TASKS_PER_WORKER) \
            if isinstance(runner, Batchable) else auto_batch(len(todo), engine.workers)
    batch = max(1, int(batch))
    code = code_version()
    started = time.perf_counter()
    counts = {'done': 0, 'failed': 0}
    if display is not None:
        display.start(len(todo))
    try:
        _execute(out_dir, todo, finished, engine, batch, runner, code, say,
                 display, counts, started)
    finally:
        if display is not None:
            display.close()
        if own_engine:
            engine.close()
    facts = {'tasks': len(all_runs), 'skipped': skipped, 'ran': len(todo),
             'failed': counts['failed'], 'wall_s': time.perf_counter() - started,
             'jobs': engine.workers, 'engine': engine.describe(), 'batch': batch,
             'code': code, 'env': environment()}
    return [finished[r.key] for r in all_runs], facts


def _execute(out_dir: Path, todo: Sequence[Run], finished: Dict[str, Dict], engine: Engine,
             batch: int, runner: Callable, code: str, say: Callable[[str], None],
             display: Optional[ProgressDisplay], counts: Dict[str, int],
             started: float) -> None:
    """Run ``todo`` on ``engine``; append each row to runs.jsonl once, as it comes."""
    if not todo:
        return
    results = out_dir / RESULTS_FILE
    cut = results.exists() and results.stat().st_size > 0 and \
        not results.read_bytes().endswith(b'\n')
    written = set()
    width = len(str(len(todo)))
    with results.open('a', encoding='utf-8') as sink:
        if cut:
            sink.write('\n')       # end a line cut short, so the next one starts clean
        for index, result in engine.imap_unordered(runner, todo, batch):
            run = todo[index]
            if run.key in written:
                continue            # a result that came twice: written once
            if isinstance(result, Lost):
                row = failure_row(run, result.reason)
            else:
                row = result
                if row.get('code') != code or row.get('key') != run.key:
                    raise StudyError(
                        f'{engine.describe()} ran {run.task.scenario} with code version '
                        f'{row.get("code")}, this process has {code}: install the same '
                        'consensus_agent wherever the runs execute')
            written.add(run.key)
            finished[run.key] = row
            sink.write(json.dumps(row, sort_keys=True) + '\n')
            sink.flush()
            failed = is_failure(row)
            counts['done'] += 1
            counts['failed'] += int(failed)
            if display is not None:
                display.update(1, int(failed))
            elapsed = time.perf_counter() - started
            eta = elapsed / counts['done'] * (len(todo) - counts['done'])
            label = run.task.variant.label()
            wall = f'{row["wall_s"]:.1f} s; ' if row.get('wall_s') is not None else ''
            say(f'[{counts["done"]:{width}d}/{len(todo)}] {run.task.scenario} '
                + (f'({label}) ' if label else '')
                + f'{run.task.behaviour}: {_verdict(row)} ({wall}eta {eta / 60.0:.1f} min)')


# --------------------------------------------------------------------------- summaries


def _percentile(values: Sequence[float], q: float) -> Optional[float]:
    return float(np.percentile(values, q)) if len(values) else None


def _kind_per_run(group: Sequence[Mapping], kind: str) -> Optional[float]:
    """Return the contacts of ``kind`` per run of ``group`` (None: rows without the count)."""
    counts = [r.get('contacts_' + kind) for r in group]
    if not counts or any(c is None for c in counts):
        return None
    return sum(counts) / len(counts)


def _median(values: Sequence[float]) -> Optional[float]:
    return _percentile(values, 50.0)


def _ordered(values: Iterable) -> list:
    out = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def sweep_fields(rows: Sequence[Mapping]) -> List[str]:
    """Return the sweep's columns of ``rows``: ``robots`` for large arenas, then the fields set."""
    fields = ['robots'] if any(r['scenario'].startswith('large_') for r in rows) else []
    for r in rows:
        for field in (r.get('sets') or {}):
            if field not in fields:
                fields.append(field)
    return fields


def variant_of(row: Mapping) -> str:
    """Return the label of a row's sweep combination ('' for a plain study)."""
    return row.get('variant') or ''


def _flat(row: Mapping) -> Dict:
    out = dict(row)
    out.update(row.get('sets') or {})
    return out


def summarise(rows: Sequence[Mapping]) -> List[Dict]:
    """Return one summary row per behaviour, sweep combination and zone fraction."""
    fields = sweep_fields(rows)
    out = []
    for b in _ordered(r['behaviour'] for r in rows):
        for v in _ordered(variant_of(r) for r in rows):
            for z in sorted(_ordered(r['zones'] for r in rows)):
                group = [r for r in rows if r['behaviour'] == b and variant_of(r) == v
                         and r['zones'] == z]
                if not group:
                    continue
                failed = [r for r in group if is_failure(r)]
                group = [r for r in group if not is_failure(r)]
                ok = [r for r in group if r['success']]
                times = [r['time_s'] for r in ok]
                ratios = [r['time_ratio'] for r in ok if r['time_ratio'] is not None]
                backtracks = [r['backtracks'] for r in group]
                contacts = [r['collisions'] for r in group]
                collisions = sum(contacts)
                cell = {'behaviour': b, 'variant': v}
                first = _flat((group or failed)[0])
                cell.update({f: first.get(f) for f in fields})
                cell.update({
                    'zones': z, 'runs': len(group), 'failed': len(failed),
                    'successes': len(ok),
                    'success_rate': len(ok) / len(group) if group else None,
                    'reached': sum(bool(r['reached']) for r in group),
                    'false_consensus': sum(bool(r['false_consensus']) for r in group),
                    'time_median_s': _median(times), 'time_p90_s': _percentile(times, 90.0),
                    'ratio_median': _median(ratios), 'ratio_p90': _percentile(ratios, 90.0),
                    'backtracks_mean': float(np.mean(backtracks)) if group else None,
                    'backtracks_median': _median(backtracks), 'collisions': collisions,
                    'collisions_per_run': collisions / len(group) if group else None,
                    'contacts_median': _median(contacts),
                    'contacts_p90': _percentile(contacts, 90.0),
                    **{'contacts_%s_per_run' % kind: _kind_per_run(group, kind)
                       for kind in ('robot', 'obstacle', 'wall')},
                    'bound_violations': sum(1 for r in group if r['reached']
                                            and r['time_s'] < r['lower_bound_s'] - 1e-9),
                })
                out.append(cell)
    return out


def _by_arena(rows: Sequence[Mapping], behaviour: str) -> Dict[str, Mapping]:
    return {r['scenario']: r for r in rows if r['behaviour'] == behaviour
            and not is_failure(r)}


def paired(rows: Sequence[Mapping], zones: Optional[float] = None) -> Dict:
    """
    Return the paired comparisons of the hybrid with history following and back-tracking.

    ``rows`` are those of one sweep combination.  Over the arenas of ``zones``
    (all if None) on which the behaviours concerned all ran:

    * ``history_arenas``: where history following succeeds; ``hybrid_ok_there``:
      of those, where the hybrid succeeds too; over the arenas where both do,
      ``median_history_s``, ``median_hybrid_s``, their ratio ``median_ratio``
      and the median and largest per-arena ratio hybrid / history;
    * ``backtracking_arenas``: where back-tracking succeeds;
      ``hybrid_ok_where_backtracking``: of those, where the hybrid does, and
      ``hybrid_failures_where_backtracking``: the others' names;
    * ``hybrid_rate`` and ``backtracking_rate``: success rates over the common
      arenas; ``false_history``: arenas where history following ends in a false
      consensus, ``hybrid_ok_where_false``: of those, where the hybrid succeeds.

    Keys whose behaviours are missing are left out; failure rows do not count.
    """
    if zones is not None:
        rows = [r for r in rows if r['zones'] == zones]
    hyb = _by_arena(rows, HYBRID)
    out: Dict = {}
    hist = _by_arena(rows, 'history')
    if hyb and hist:
        common = sorted(set(hyb) & set(hist))
        good = [a for a in common if hist[a]['success']]
        both = [a for a in good if hyb[a]['success']]
        ratios = [hyb[a]['time_s'] / hist[a]['time_s'] for a in both]
        h_med = _median([hist[a]['time_s'] for a in both])
        y_med = _median([hyb[a]['time_s'] for a in both])
        false = [a for a in common if hist[a]['false_consensus']]
        out.update({
            'history_common': len(common), 'history_arenas': len(good),
            'hybrid_ok_there': len(both), 'median_history_s': h_med, 'median_hybrid_s': y_med,
            'median_ratio': None if not both else y_med / h_med,
            'ratio_median_per_arena': _median(ratios),
            'ratio_max_per_arena': max(ratios) if ratios else None,
            'identical_time': sum(1 for a in both if hyb[a]['time_s'] == hist[a]['time_s']),
            'false_history': len(false),
            'hybrid_ok_where_false': sum(1 for a in false if hyb[a]['success']),
        })
    back = _by_arena(rows, 'backtracking')
    if hyb and back:
        common = sorted(set(hyb) & set(back))
        good = [a for a in common if back[a]['success']]
        out.update({
            'backtracking_common': len(common),
            'hybrid_rate': (sum(1 for a in common if hyb[a]['success']) / len(common)
                            if common else None),
            'backtracking_rate': len(good) / len(common) if common else None,
            'backtracking_arenas': len(good),
            'hybrid_ok_where_backtracking': sum(1 for a in good if hyb[a]['success']),
            'hybrid_failures_where_backtracking': [a for a in good if not hyb[a]['success']],
        })
    return out


# --------------------------------------------------------------------------- files


def _cell(value) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, list):
        return json.dumps(value)
    return str(value)


def write_csv(rows: Sequence[Mapping], path: Path, columns: Sequence[str]) -> Path:
    """Write ``rows`` with ``columns`` as CSV (a sweep's fields taken from ``sets``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            flat = _flat(row)
            writer.writerow([_cell(flat.get(c)) for c in columns])
    return path


def run_columns(rows: Sequence[Mapping]) -> Tuple[str, ...]:
    """Return the columns of runs.csv for ``rows``: :data:`RUN_COLUMNS` and the sweep's."""
    extra = [f for f in sweep_fields(rows) if f not in RUN_COLUMNS]
    k = RUN_COLUMNS.index('robots') + 1
    return RUN_COLUMNS[:k] + tuple(extra) + RUN_COLUMNS[k:]


def summary_columns(rows: Sequence[Mapping]) -> Tuple[str, ...]:
    """Return the columns of summary.csv for ``rows``: the sweep's after ``behaviour``."""
    return SUMMARY_COLUMNS[:1] + tuple(sweep_fields(rows)) + SUMMARY_COLUMNS[1:]


def without_timing(row: Mapping) -> Dict:
    """Return ``row`` without the columns that differ from one run of a key to the next."""
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS}


def _colour(behaviour: str, k: int) -> str:
    return BEHAVIOUR_COLOURS.get(behaviour, f'C{k % 10}')


def _panels(labels: Sequence[str]):
    """Return a figure and one axes per sweep combination (one plain axes for none)."""
    if len(labels) <= 1:
        fig = new_figure(FIGURE_PX, FIGURE_DPI)
        return fig, [fig.add_subplot(1, 1, 1)]
    cols = min(3, len(labels))
    rows = math.ceil(len(labels) / cols)
    fig = new_figure((PANEL_PX[0] * cols, PANEL_PX[1] * rows), FIGURE_DPI)
    axes = []
    for k, label in enumerate(labels):
        ax = fig.add_subplot(rows, cols, k + 1, sharey=axes[0] if axes else None)
        ax.set_title(label, fontsize=9)
        axes.append(ax)
    return fig, axes


def _finish_zone_plot(fig, axes, path: Path, ylabel: str, legend_at: str,
                      title: str) -> Path:
    """Label plots against the zone fraction, add grid, legend and title; save them."""
    for ax in axes:
        ax.set_xlabel('no-comm zones [% of the interior]')
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(loc=legend_at, fontsize=8)
    if len(axes) == 1:
        axes[0].set_title(title, fontsize=10)
    else:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def plot_success(summary: Sequence[Mapping], path: Path) -> Path:
    """Plot the success rate against the zone fraction, one line per behaviour."""
    labels = _ordered(variant_of(s) for s in summary)
    fig, axes = _panels(labels)
    for ax, v in zip(axes, labels):
        cells_v = [s for s in summary if variant_of(s) == v and s['success_rate'] is not None]
        for k, b in enumerate(_ordered(s['behaviour'] for s in summary)):
            cells = sorted((s for s in cells_v if s['behaviour'] == b), key=lambda s: s['zones'])
            if cells:
                ax.plot([100.0 * s['zones'] for s in cells],
                        [100.0 * s['success_rate'] for s in cells],
                        marker='o', color=_colour(b, k), label=b)
        ax.set_ylim(-3, 103)
    return _finish_zone_plot(fig, axes, path, 'success rate [%]', 'lower left',
                             'Consensus reached, no false consensus')


def plot_median_time(summary: Sequence[Mapping], path: Path) -> Path:
    """Plot the median (solid) and p90 (dotted) consensus time against the zone fraction."""
    labels = _ordered(variant_of(s) for s in summary)
    fig, axes = _panels(labels)
    for ax, v in zip(axes, labels):
        for k, b in enumerate(_ordered(s['behaviour'] for s in summary)):
            cells = sorted((s for s in summary if s['behaviour'] == b and variant_of(s) == v
                            and s['time_median_s'] is not None), key=lambda s: s['zones'])
            if not cells:
                continue
            x = [100.0 * s['zones'] for s in cells]
            ax.plot(x, [s['time_median_s'] for s in cells], marker='o', color=_colour(b, k),
                    label=f'{b} (median)')
            ax.plot(x, [s['time_p90_s'] for s in cells], linestyle=':', color=_colour(b, k))
    return _finish_zone_plot(fig, axes, path, 'consensus time [s]', 'upper left',
                             'Successful runs: median (solid) and 90th percentile (dotted)')


def plot_times_box(rows: Sequence[Mapping], path: Path) -> Path:
    """Box-plot the successful runs' consensus times per zone fraction and behaviour."""
    labels = _ordered(variant_of(r) for r in rows)
    fig, axes = _panels(labels)
    behaviours = _ordered(r['behaviour'] for r in rows)
    zones = sorted(_ordered(r['zones'] for r in rows))
    width = 0.8 / max(len(behaviours), 1)
    for ax, v in zip(axes, labels):
        for k, b in enumerate(behaviours):
            data, positions = [], []
            for m, z in enumerate(zones):
                times = [r['time_s'] for r in rows if r['behaviour'] == b and r['zones'] == z
                         and variant_of(r) == v and not is_failure(r) and r['success']]
                if times:
                    data.append(times)
                    positions.append(m + (k - (len(behaviours) - 1) / 2.0) * width)
            if not data:
                continue
            parts = ax.boxplot(data, positions=positions, widths=width * 0.85,
                               patch_artist=True, manage_ticks=False,
                               flierprops={'markersize': 2})
            for box in parts['boxes']:
                box.set_facecolor(_colour(b, k))
                box.set_alpha(0.75)
            for median in parts['medians']:
                median.set_color('black')
            if ax is axes[0]:
                ax.plot([], [], color=_colour(b, k), linewidth=6, alpha=0.75, label=b)
        ax.set_xticks(range(len(zones)))
        ax.set_xticklabels([f'{100.0 * z:g}%' for z in zones])
        ax.set_xlabel('no-comm zones [% of the interior]')
        ax.set_ylabel('consensus time [s]')
        ax.grid(True, axis='y', alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(loc='upper left', fontsize=8)
    title = 'Consensus time of the successful runs'
    if len(axes) == 1:
        axes[0].set_title(title, fontsize=10)
    else:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def _num(value, fmt: str = '.1f', none: str = '–') -> str:
    return none if value is None else format(value, fmt)


def _kinds(summary: Mapping) -> str:
    """Return a summary's contacts per run by kind, robot / obstacle / wall."""
    values = [summary.get('contacts_%s_per_run' % k) for k in ('robot', 'obstacle', 'wall')]
    return '–' if any(v is None for v in values) else ' / '.join('%.2f' % v for v in values)


def _pct(part: int, whole: int) -> str:
    return '–' if not whole else f'{100.0 * part / whole:.1f}% ({part}/{whole})'


def _value(value) -> str:
    if value is None:
        return '–'
    if isinstance(value, list):
        return '[' + ', '.join(_value(v) for v in value) + ']'
    return f'{value:g}' if isinstance(value, float) else str(value)


def _header(rows: Sequence[Mapping], facts: Mapping, settings: Mapping, seed: int) -> List[str]:
    zones = sorted(_ordered(r['zones'] for r in rows))
    behaviours = _ordered(r['behaviour'] for r in rows)
    combos = _ordered(variant_of(r) for r in rows)
    arenas = len(_ordered(r['seed'] for r in rows))
    fields = sweep_fields(rows)
    gen = settings['generator']
    steps = settings['steps'] or gen['step_max']
    step_s = load_scenario(gen['base']).step_s
    if settings.get('robots'):
        robots = (f'large arenas of {", ".join(str(n) for n in settings["robots"])} robots '
                  '(area scaled with the robots, each hearing its 4 nearest and its 2 '
                  'neighbours on a tour through all)')
    else:
        robots = f'{gen["robots"]} robots, adjacency {gen["adjacency"]}'
    sweep = ''
    if len(combos) > 1:
        sweep = f' x {len(combos)} combinations of {", ".join(fields)}'
    elif combos and combos[0]:
        sweep = f' with {combos[0]}'
    ran = facts.get('engine') or (f'{facts["jobs"]} process'
                                  + ('es' if facts['jobs'] > 1 else ''))
    failed = sum(1 for r in rows if is_failure(r))
    return [
        '# Monte Carlo study: consensus on random arenas', '',
        f'{arenas} random arenas per zone fraction ({", ".join(f"{100 * z:g}%" for z in zones)})'
        f'{sweep} x {len(behaviours)} behaviours ({", ".join(behaviours)}) = {len(rows)} runs; '
        f'arena seeds {seed}..{seed + arenas - 1}, {robots}, '
        f'{gen["obstacles"]} obstacles, at most {steps} steps '
        f'({steps * step_s:g} s at T = {step_s:g} s) per run.', '',
        f'This invocation ran {facts["ran"]} runs ({facts["skipped"]} were already done) in '
        f'{facts["wall_s"]:.0f} s of wall time on {ran}; the {len(rows)} runs took '
        f'{sum(r.get("wall_s") or 0.0 for r in rows):.0f} s of simulation in all'
        + (f'; {failed} gave no result (see Failures)' if failed else '') + '.', '',
        'A run succeeds when consensus is reached and no agent ends in a false consensus. '
        'Times are those of the successful runs. The ratio is consensus time over the lower '
        'bound: step_min T plus the time the farthest agent needs to drive straight from its '
        'start to where it rests, from rest to rest at v_max with accelerations a and d '
        '(obstacles ignored).', '',
    ]


def markdown(rows: Sequence[Mapping], summary: Sequence[Mapping], facts: Mapping,
             settings: Mapping, seed: int, figures: bool = True) -> str:
    """Return the study's report as Markdown."""
    zones = sorted(_ordered(r['zones'] for r in rows))
    behaviours = _ordered(r['behaviour'] for r in rows)
    fields = sweep_fields(rows)
    failed_any = any(s['failed'] for s in summary)
    lines = _header(rows, facts, settings, seed)
    head = ['behaviour'] + fields + ['zones', 'success'] + (['failed'] if failed_any else []) \
        + ['false consensus', 'median time [s]', 'p90 time [s]', 'median ratio', 'p90 ratio',
           'back-tracks / run', 'contacts / run: mean', 'median', 'p90',
           'robot / obstacle / wall']
    lines += ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for s in summary:
        cells = [s['behaviour']] + [_value(s.get(f)) for f in fields] + [
            f'{100 * s["zones"]:g}%', _pct(s['successes'], s['runs'])]
        if failed_any:
            cells.append(str(s['failed']))
        cells += [str(s['false_consensus']), _num(s['time_median_s']), _num(s['time_p90_s']),
                  _num(s['ratio_median'], '.2f'), _num(s['ratio_p90'], '.2f'),
                  _num(s['backtracks_mean']), _num(s['collisions_per_run'], '.2f'),
                  _num(s['contacts_median'], 'g'), _num(s['contacts_p90'], '.1f'),
                  _kinds(s)]
        lines.append('| ' + ' | '.join(cells) + ' |')
    violations = sum(s['bound_violations'] for s in summary)
    lines += ['', f'Runs faster than their lower bound: {violations}.']
    if HYBRID in behaviours:
        lines += ['', '## The hybrid against history following and back-tracking']
        combos = _ordered(variant_of(r) for r in rows)
        for v in combos:
            while lines[-1] == '':
                lines.pop()
            if len(combos) > 1:
                lines += ['', f'### {v}']
            lines += ['']
            lines += _paired_lines([r for r in rows if variant_of(r) == v], zones)
        while lines[-1] == '':
            lines.pop()
    failures = [r for r in rows if is_failure(r)]
    if failures:
        lines += ['', '## Failures', '',
                  f'{len(failures)} runs gave no result; a rerun with --retry-failures runs '
                  'them again.', '']
        for r in failures[:20]:
            label = f' ({variant_of(r)})' if variant_of(r) else ''
            lines.append(f'- `{r["scenario"]}`{label} {r["behaviour"]}: {r["error"]}')
        if len(failures) > 20:
            lines.append(f'- and {len(failures) - 20} more (runs.csv, column error)')
    if figures:
        lines += ['', '## Figures', '', '![Success rate](success.png)', '',
                  '![Median consensus time](median_time.png)', '',
                  '![Consensus times](times_box.png)']
    lines += ['', '## Environment', ''] + _environment_lines(rows, facts)
    lines += ['', '## Files', '',
              '`runs.csv` (one row per run), `summary.csv` (the table above), `runs.jsonl` '
              '(the results as they finished, keyed by run; a rerun with the same `--out` '
              'skips them).',
              'An arena reruns alone: `consensus-batch generate --seed SEED --zones FRACTION '
              '--out DIR` (with `--robots N` for a large arena), then `consensus-batch run '
              'DIR/<scenario>.yaml --behaviour BEHAVIOUR`' + (
                  ', with the fields of its combination set in the file.' if fields and
                  fields != ['robots'] else '.')]
    return '\n'.join(lines) + '\n'


def _environment_lines(rows: Sequence[Mapping], facts: Mapping) -> List[str]:
    """Describe where the rows were computed: each environment and code version, counted."""
    seen: Dict[str, List] = {}
    for r in rows:
        env = r.get('env')
        if not env:
            continue
        key = json.dumps([env, r.get('code')], sort_keys=True)
        seen.setdefault(key, [env, r.get('code'), 0])[2] += 1
    out = []
    for env, code, count in seen.values():
        out.append(f'- {count} runs: Python {env.get("python")}, numpy {env.get("numpy")}, '
                   f'kernels {env.get("kernels", "numpy")}, '
                   f'{env.get("cpu")} ({env.get("machine")}, {env.get("cores")} cores, '
                   f'{env.get("system")}), code version {code}')
    env = facts.get('env')
    if env:
        out.append(f'- this report: Python {env.get("python")}, numpy {env.get("numpy")}, '
                   f'{env.get("cpu")}, code version {facts.get("code")}; runs on '
                   f'{facts.get("engine")}, {facts.get("batch")} per task')
    return out or ['- not recorded']


def _paired_lines(rows: Sequence[Mapping], zones: Sequence[float]) -> List[str]:
    levels = [(f'{100 * z:g}%', paired(rows, z)) for z in zones] + [('all', paired(rows))]
    out = []
    if any('history_arenas' in p for _, p in levels):
        out += ['On the arenas where history following succeeds: how often the hybrid '
                'succeeds too, and, where both do, the median times and their ratio '
                '(hybrid / history), with the median and largest per-arena ratio.', '',
                '| zones | history succeeds | hybrid succeeds there | median history [s] '
                '| median hybrid [s] | ratio of medians | per-arena ratio: median / max '
                '| same time |', '|---|---|---|---|---|---|---|---|']
        for label, p in levels:
            if 'history_arenas' not in p:
                continue
            out.append(
                f'| {label} | {p["history_arenas"]}/{p["history_common"]} '
                f'| {_pct(p["hybrid_ok_there"], p["history_arenas"])} '
                f'| {_num(p["median_history_s"])} | {_num(p["median_hybrid_s"])} '
                f'| {_num(p["median_ratio"], ".3f")} '
                f'| {_num(p["ratio_median_per_arena"], ".3f")} / '
                f'{_num(p["ratio_max_per_arena"], ".3f")} '
                f'| {p["identical_time"]}/{p["hybrid_ok_there"]} |')
        out += ['', 'Where history following ends in a false consensus, the hybrid succeeds '
                'on ' + ', '.join(f'{label}: {p["hybrid_ok_where_false"]}/{p["false_history"]}'
                                  for label, p in levels if 'false_history' in p) + '.', '']
    if any('backtracking_arenas' in p for _, p in levels):
        out += ['Success rates of the hybrid and of back-tracking on the same arenas, and how '
                'often the hybrid succeeds where back-tracking does.', '',
                '| zones | hybrid | back-tracking | hybrid succeeds where back-tracking does |',
                '|---|---|---|---|']
        for label, p in levels:
            if 'backtracking_arenas' not in p or p['hybrid_rate'] is None:
                continue
            out.append(f'| {label} | {_num(100 * p["hybrid_rate"], ".1f")}% '
                       f'| {_num(100 * p["backtracking_rate"], ".1f")}% '
                       f'| {_pct(p["hybrid_ok_where_backtracking"], p["backtracking_arenas"])} |')
        failures = paired(rows).get('hybrid_failures_where_backtracking', [])
        if failures:
            shown = ', '.join(f'`{a}`' for a in failures[:20])
            more = f' and {len(failures) - 20} more' if len(failures) > 20 else ''
            out += ['', f'Arenas where back-tracking succeeds and the hybrid does not: '
                    f'{shown}{more}.']
    return out


def write_report(out_dir: Path, rows: Sequence[Mapping], facts: Mapping, settings: Mapping,
                 seed: int, figures: bool = True) -> Dict[str, Path]:
    """Write runs.csv, summary.csv, report.md and (with ``figures``) the PNGs."""
    out_dir = Path(out_dir)
    summary = summarise(rows)
    written = {'runs': write_csv(rows, out_dir / 'runs.csv', run_columns(rows)),
               'summary': write_csv(summary, out_dir / 'summary.csv', summary_columns(rows))}
    if figures:
        written['success'] = plot_success(summary, out_dir / 'success.png')
        written['median_time'] = plot_median_time(summary, out_dir / 'median_time.png')
        written['times_box'] = plot_times_box(rows, out_dir / 'times_box.png')
    report = out_dir / 'report.md'
    report.write_text(markdown(rows, summary, facts, settings, seed, figures), encoding='utf-8')
    written['report'] = report
    return written


__all__ = ['auto_batch', 'batch_order', 'DEFAULT_BEHAVIOURS', 'DEFAULT_RUNS', 'DEFAULT_ZONES',
           'is_failure', 'load_results', 'lower_bound', 'make_tasks', 'markdown',
           'min_travel_time', 'paired', 'resolve_all', 'run_columns', 'run_study', 'run_task',
           'settings_dict', 'StudyError', 'summarise', 'summary_columns', 'sweep_fields', 'Task',
           'Variant', 'without_timing', 'write_report']
