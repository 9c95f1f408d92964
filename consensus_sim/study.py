"""
A Monte Carlo study: behaviours on the same random arenas (``consensus-batch study``).

Arena ``k`` of a study with seed ``S`` is :func:`consensus_sim.generator.generate`
with seed ``S + k`` at each zone fraction (so one seed's arenas share robots and
obstacles across the fractions), and every behaviour runs on every arena.  The
runs are spread over a process pool; each finished run is appended at once to
``runs.jsonl`` in the output directory, and a rerun with the same directory
skips every (scenario, behaviour) pair already there, so an interrupted study
resumes where it stopped and a study with more arenas extends a smaller one.
``study.json`` keeps the settings that decide a run's result (generator
options, steps); a directory written with other settings is refused.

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
(one row per run), ``summary.csv`` (one row per behaviour and zone fraction),
``report.md``, and the figures ``success.png``, ``median_time.png`` and
``times_box.png``.
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
import csv
from dataclasses import dataclass
import functools
import json
import math
from pathlib import Path
import sys
import time
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from consensus_agent.behaviours import BEHAVIOURS, HYBRID
from consensus_agent.scenario import Scenario
from consensus_agent.scenario_loader import load_scenario, scenario_from_dict, zone_fraction
from consensus_sim.batch import simulate
from consensus_sim.figures import new_figure, save_png
from consensus_sim.generator import (generate, GeneratorOptions, options_dict,
                                     scenario_name)
import numpy as np

DEFAULT_RUNS = 200
DEFAULT_ZONES = (0.03, 0.05, 0.10)
DEFAULT_BEHAVIOURS = ('backtracking', 'history', HYBRID, 'memoryless')
RESULTS_FILE = 'runs.jsonl'
SETTINGS_FILE = 'study.json'
FORMAT = 1

RUN_COLUMNS = ('scenario', 'seed', 'zones', 'zone_fraction', 'behaviour', 'success',
               'reached', 'false_consensus', 'time_s', 'steps', 'steps_run', 'lower_bound_s',
               'time_ratio', 'backtracks', 'backtracks_max', 'collisions', 'disconnected_s',
               'wall_s')
SUMMARY_COLUMNS = ('behaviour', 'zones', 'runs', 'successes', 'success_rate', 'reached',
                   'false_consensus', 'time_median_s', 'time_p90_s', 'ratio_median',
                   'ratio_p90', 'backtracks_mean', 'backtracks_median', 'collisions',
                   'collisions_per_run', 'bound_violations')

#: Colours of the behaviours in the figures (Okabe-Ito, colour-blind safe).
BEHAVIOUR_COLOURS = {'memoryless': '#999999', 'peer': '#56b4e9', 'backtracking': '#0072b2',
                     'history': '#e69f00', HYBRID: '#009e73'}
FIGURE_PX = (800, 450)
FIGURE_DPI = 100


class StudyError(ValueError):
    """A study that cannot run as asked (bad settings, a directory of another study)."""


@dataclass(frozen=True)
class Task:
    """One run of a study: a behaviour on the arena of a seed at a zone fraction."""

    seed: int
    zones: float
    behaviour: str

    @property
    def scenario(self) -> str:
        """Return the arena's scenario name."""
        return scenario_name(self.seed, self.zones)

    @property
    def key(self) -> Tuple[str, str]:
        """Return the (scenario, behaviour) pair that identifies the run."""
        return (self.scenario, self.behaviour)


def make_tasks(runs: int, zones: Sequence[float], behaviours: Sequence[str],
               seed: int = 0) -> List[Task]:
    """Return every run of a study, arena by arena (all fractions and behaviours of one)."""
    return [Task(seed + k, float(z), b) for k in range(runs) for z in zones for b in behaviours]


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

    ``final_xy`` is (n, 2): where each agent rests in the consensus.  See the
    module docstring.
    """
    m = scenario.motion
    start = np.array([(r.x, r.y) for r in scenario.robots], dtype=float)
    far = float(np.max(np.hypot(*(np.asarray(final_xy, dtype=float) - start).T)))
    return scenario.consensus.step_min * scenario.step_s + min_travel_time(
        far, m.v_max, m.accel, m.decel)


# --------------------------------------------------------------------------- one run


@functools.lru_cache(maxsize=16)
def _arena(seed: int, zones: float, options: GeneratorOptions) -> Tuple[Scenario, float]:
    data = generate(seed, zones, options)
    scenario = scenario_from_dict(data, data['name'])
    return scenario, zone_fraction(scenario)


def run_task(task: Task, options: GeneratorOptions = GeneratorOptions(),
             steps: Optional[int] = None) -> Dict:
    """Run one task and return its result row (see :data:`RUN_COLUMNS`)."""
    scenario, measured = _arena(task.seed, task.zones, options)
    started = time.perf_counter()
    result = simulate(scenario, task.behaviour, steps=steps)
    wall = time.perf_counter() - started
    o = result.outcome
    success = bool(o.reached and not o.false_consensus)
    bound = lower_bound(scenario, result.states[-1, :, 0:2]) if o.reached else None
    return {
        'scenario': task.scenario, 'seed': task.seed, 'zones': task.zones,
        'zone_fraction': round(measured, 6), 'behaviour': task.behaviour,
        'success': success, 'reached': bool(o.reached),
        'false_consensus': bool(o.false_consensus), 'time_s': o.time_s, 'steps': o.step,
        'steps_run': o.steps_run,
        'lower_bound_s': None if bound is None else round(bound, 6),
        'time_ratio': None if bound is None or bound <= 0 else round(o.time_s / bound, 6),
        'backtracks': int(sum(o.backtracks)), 'backtracks_max': int(max(o.backtracks)),
        'collisions': int(o.collisions),
        'disconnected_s': round(float(sum(o.disconnected_s)), 6), 'wall_s': round(wall, 4),
    }


# --------------------------------------------------------------------------- the study


def settings_dict(options: GeneratorOptions, steps: Optional[int]) -> Dict:
    """Return the settings that decide a run's result, as kept in study.json."""
    return {'format': FORMAT, 'generator': options_dict(options), 'steps': steps}


def _check_settings(out_dir: Path, settings: Dict) -> None:
    path = out_dir / SETTINGS_FILE
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError as exc:
            raise StudyError(f'{path}: unreadable ({exc})') from None
        if old != settings:
            changed = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
            raise StudyError(f'{out_dir} holds a study with other settings ({", ".join(changed)}'
                             f' differ); use another --out directory')
    else:
        path.write_text(json.dumps(settings, indent=2) + '\n')


def load_results(out_dir: Path) -> Dict[Tuple[str, str], Dict]:
    """Return the finished runs in ``out_dir``, keyed by (scenario, behaviour)."""
    path = Path(out_dir) / RESULTS_FILE
    rows: Dict[Tuple[str, str], Dict] = {}
    if not path.exists():
        return rows
    with path.open(encoding='utf-8') as handle:
        for line in handle:
            try:
                row = json.loads(line)
            except ValueError:
                continue        # a line cut short by an interruption: that run reruns
            if isinstance(row, dict) and 'scenario' in row and 'behaviour' in row:
                rows[(row['scenario'], row['behaviour'])] = row
    return rows


def _verdict(row: Mapping) -> str:
    if row['success']:
        return f'consensus at {row["time_s"]:.1f} s (bound {row["lower_bound_s"]:.1f} s)'
    if row['false_consensus']:
        return 'false consensus'
    return 'no consensus'


def stderr_line(text: str) -> None:
    """Print a progress line on stderr."""
    print(text, file=sys.stderr, flush=True)


def run_study(out_dir: Path, runs: int = DEFAULT_RUNS,
              zones: Sequence[float] = DEFAULT_ZONES,
              behaviours: Sequence[str] = DEFAULT_BEHAVIOURS, seed: int = 0, jobs: int = 1,
              steps: Optional[int] = None, options: GeneratorOptions = GeneratorOptions(),
              progress: Optional[Callable[[str], None]] = stderr_line) -> Tuple[List[Dict], Dict]:
    """
    Run (or resume) a study; return its rows in task order and facts about this invocation.

    The facts: ``tasks``, ``skipped`` (finished before), ``ran`` and ``wall_s``.
    """
    if runs < 1:
        raise StudyError(f'runs: expected >= 1, got {runs}')
    unknown = [b for b in behaviours if b not in BEHAVIOURS]
    if unknown or not behaviours:
        raise StudyError(f'behaviours: expected some of {", ".join(BEHAVIOURS)}, got '
                         f'{", ".join(behaviours) or "none"}')
    if not zones or any(not 0.0 < z <= 0.5 for z in zones):
        raise StudyError(f'zones: expected fractions in (0, 0.5], got {list(zones)}')
    options.check()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _check_settings(out_dir, settings_dict(options, steps))
    todo_all = make_tasks(runs, zones, behaviours, seed)
    finished = load_results(out_dir)
    todo = [t for t in todo_all if t.key not in finished]
    skipped = len(todo_all) - len(todo)
    if progress is not None and skipped:
        progress(f'{skipped} of {len(todo_all)} runs already in {out_dir / RESULTS_FILE}; '
                 f'{len(todo)} to run')
    started = time.perf_counter()
    results = out_dir / RESULTS_FILE
    cut = results.exists() and results.stat().st_size > 0 and \
        not results.read_bytes().endswith(b'\n')
    with results.open('a', encoding='utf-8') as sink:
        if cut:
            sink.write('\n')       # end a line cut short, so the next one starts clean

        def done(task: Task, row: Dict, count: int) -> None:
            finished[task.key] = row
            sink.write(json.dumps(row, sort_keys=True) + '\n')
            sink.flush()
            if progress is not None:
                elapsed = time.perf_counter() - started
                eta = elapsed / count * (len(todo) - count)
                progress(f'[{count:{len(str(len(todo)))}d}/{len(todo)}] {task.scenario} '
                         f'{task.behaviour}: {_verdict(row)} ({row["wall_s"]:.1f} s; '
                         f'eta {eta / 60.0:.1f} min)')

        if jobs <= 1:
            for count, task in enumerate(todo, start=1):
                done(task, run_task(task, options, steps), count)
        elif todo:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futures = {pool.submit(run_task, t, options, steps): t for t in todo}
                for count, future in enumerate(as_completed(futures), start=1):
                    done(futures[future], future.result(), count)
    facts = {'tasks': len(todo_all), 'skipped': skipped, 'ran': len(todo),
             'wall_s': time.perf_counter() - started, 'jobs': jobs}
    return [finished[t.key] for t in todo_all], facts


# --------------------------------------------------------------------------- summaries


def _percentile(values: Sequence[float], q: float) -> Optional[float]:
    return float(np.percentile(values, q)) if len(values) else None


def _median(values: Sequence[float]) -> Optional[float]:
    return _percentile(values, 50.0)


def _ordered(values: Iterable) -> list:
    out = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def summarise(rows: Sequence[Mapping]) -> List[Dict]:
    """Return one summary row per behaviour and zone fraction (see :data:`SUMMARY_COLUMNS`)."""
    out = []
    for b in _ordered(r['behaviour'] for r in rows):
        for z in sorted(_ordered(r['zones'] for r in rows)):
            group = [r for r in rows if r['behaviour'] == b and r['zones'] == z]
            if not group:
                continue
            ok = [r for r in group if r['success']]
            times = [r['time_s'] for r in ok]
            ratios = [r['time_ratio'] for r in ok if r['time_ratio'] is not None]
            backtracks = [r['backtracks'] for r in group]
            collisions = sum(r['collisions'] for r in group)
            out.append({
                'behaviour': b, 'zones': z, 'runs': len(group), 'successes': len(ok),
                'success_rate': len(ok) / len(group),
                'reached': sum(bool(r['reached']) for r in group),
                'false_consensus': sum(bool(r['false_consensus']) for r in group),
                'time_median_s': _median(times), 'time_p90_s': _percentile(times, 90.0),
                'ratio_median': _median(ratios), 'ratio_p90': _percentile(ratios, 90.0),
                'backtracks_mean': float(np.mean(backtracks)),
                'backtracks_median': _median(backtracks), 'collisions': collisions,
                'collisions_per_run': collisions / len(group),
                'bound_violations': sum(1 for r in group if r['reached']
                                        and r['time_s'] < r['lower_bound_s'] - 1e-9),
            })
    return out


def _by_arena(rows: Sequence[Mapping], behaviour: str) -> Dict[str, Mapping]:
    return {r['scenario']: r for r in rows if r['behaviour'] == behaviour}


def paired(rows: Sequence[Mapping], zones: Optional[float] = None) -> Dict:
    """
    Return the paired comparisons of the hybrid with history following and back-tracking.

    Over the arenas of ``zones`` (all if None) on which the behaviours concerned
    all ran:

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

    Keys whose behaviours are missing are left out.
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
    return str(value)


def write_csv(rows: Sequence[Mapping], path: Path, columns: Sequence[str]) -> Path:
    """Write ``rows`` with ``columns`` as CSV and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row.get(c)) for c in columns])
    return path


def _colour(behaviour: str, k: int) -> str:
    return BEHAVIOUR_COLOURS.get(behaviour, f'C{k % 10}')


def plot_success(summary: Sequence[Mapping], path: Path) -> Path:
    """Plot the success rate against the zone fraction, one line per behaviour."""
    fig = new_figure(FIGURE_PX, FIGURE_DPI)
    ax = fig.add_subplot(1, 1, 1)
    for k, b in enumerate(_ordered(s['behaviour'] for s in summary)):
        cells = sorted((s for s in summary if s['behaviour'] == b), key=lambda s: s['zones'])
        ax.plot([100.0 * s['zones'] for s in cells], [100.0 * s['success_rate'] for s in cells],
                marker='o', color=_colour(b, k), label=b)
    ax.set_ylim(-3, 103)
    return _finish_zone_plot(fig, ax, path, 'success rate [%]', 'lower left',
                             'Consensus reached, no false consensus')


def _finish_zone_plot(fig, ax, path: Path, ylabel: str, legend_at: str, title: str) -> Path:
    """Label a plot against the zone fraction, add grid, legend and title; save it."""
    ax.set_xlabel('no-comm zones [% of the interior]')
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc=legend_at, fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def plot_median_time(summary: Sequence[Mapping], path: Path) -> Path:
    """Plot the median (solid) and p90 (dotted) consensus time against the zone fraction."""
    fig = new_figure(FIGURE_PX, FIGURE_DPI)
    ax = fig.add_subplot(1, 1, 1)
    for k, b in enumerate(_ordered(s['behaviour'] for s in summary)):
        cells = sorted((s for s in summary if s['behaviour'] == b
                        and s['time_median_s'] is not None), key=lambda s: s['zones'])
        if not cells:
            continue
        x = [100.0 * s['zones'] for s in cells]
        ax.plot(x, [s['time_median_s'] for s in cells], marker='o', color=_colour(b, k),
                label=f'{b} (median)')
        ax.plot(x, [s['time_p90_s'] for s in cells], linestyle=':', color=_colour(b, k))
    return _finish_zone_plot(fig, ax, path, 'consensus time [s]', 'upper left',
                             'Successful runs: median (solid) and 90th percentile (dotted)')


def plot_times_box(rows: Sequence[Mapping], path: Path) -> Path:
    """Box-plot the successful runs' consensus times per zone fraction and behaviour."""
    fig = new_figure(FIGURE_PX, FIGURE_DPI)
    ax = fig.add_subplot(1, 1, 1)
    behaviours = _ordered(r['behaviour'] for r in rows)
    zones = sorted(_ordered(r['zones'] for r in rows))
    width = 0.8 / max(len(behaviours), 1)
    for k, b in enumerate(behaviours):
        data, positions = [], []
        for m, z in enumerate(zones):
            times = [r['time_s'] for r in rows
                     if r['behaviour'] == b and r['zones'] == z and r['success']]
            if times:
                data.append(times)
                positions.append(m + (k - (len(behaviours) - 1) / 2.0) * width)
        if not data:
            continue
        parts = ax.boxplot(data, positions=positions, widths=width * 0.85, patch_artist=True,
                           manage_ticks=False, flierprops={'markersize': 2})
        for box in parts['boxes']:
            box.set_facecolor(_colour(b, k))
            box.set_alpha(0.75)
        for median in parts['medians']:
            median.set_color('black')
        ax.plot([], [], color=_colour(b, k), linewidth=6, alpha=0.75, label=b)
    ax.set_xticks(range(len(zones)))
    ax.set_xticklabels([f'{100.0 * z:g}%' for z in zones])
    ax.set_xlabel('no-comm zones [% of the interior]')
    ax.set_ylabel('consensus time [s]')
    ax.grid(True, axis='y', alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc='upper left', fontsize=8)
    ax.set_title('Consensus time of the successful runs', fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


def _num(value, fmt: str = '.1f', none: str = '–') -> str:
    return none if value is None else format(value, fmt)


def _pct(part: int, whole: int) -> str:
    return '–' if not whole else f'{100.0 * part / whole:.1f}% ({part}/{whole})'


def markdown(rows: Sequence[Mapping], summary: Sequence[Mapping], facts: Mapping,
             settings: Mapping, seed: int, figures: bool = True) -> str:
    """Return the study's report as Markdown."""
    zones = sorted(_ordered(r['zones'] for r in rows))
    behaviours = _ordered(r['behaviour'] for r in rows)
    arenas = len(_ordered((r['seed']) for r in rows))
    gen = settings['generator']
    steps = settings['steps'] or gen['step_max']
    step_s = load_scenario(gen['base']).step_s
    lines = [
        '# Monte Carlo study: consensus on random arenas', '',
        f'{arenas} random arenas per zone fraction ({", ".join(f"{100 * z:g}%" for z in zones)})'
        f' x {len(behaviours)} behaviours ({", ".join(behaviours)}) = {len(rows)} runs; '
        f'arena seeds {seed}..{seed + arenas - 1}, {gen["robots"]} robots, '
        f'{gen["obstacles"]} obstacles, adjacency {gen["adjacency"]}, at most {steps} steps '
        f'({steps * step_s:g} s at T = {step_s:g} s) per run.', '',
        f'This invocation ran {facts["ran"]} runs ({facts["skipped"]} were already done) in '
        f'{facts["wall_s"]:.0f} s of wall time on {facts["jobs"]} '
        f'process{"es" if facts["jobs"] > 1 else ""}; the {len(rows)} runs took '
        f'{sum(r["wall_s"] for r in rows):.0f} s of simulation in all.', '',
        'A run succeeds when consensus is reached and no agent ends in a false consensus. '
        'Times are those of the successful runs. The ratio is consensus time over the lower '
        'bound: step_min T plus the time the farthest agent needs to drive straight from its '
        'start to where it rests, from rest to rest at v_max with accelerations a and d '
        '(obstacles ignored).', '',
        '| behaviour | zones | success | false consensus | median time [s] | p90 time [s] '
        '| median ratio | p90 ratio | back-tracks / run | collisions / run |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    for s in summary:
        lines.append(
            f'| {s["behaviour"]} | {100 * s["zones"]:g}% | {_pct(s["successes"], s["runs"])} '
            f'| {s["false_consensus"]} | {_num(s["time_median_s"])} | {_num(s["time_p90_s"])} '
            f'| {_num(s["ratio_median"], ".2f")} | {_num(s["ratio_p90"], ".2f")} '
            f'| {s["backtracks_mean"]:.1f} | {s["collisions_per_run"]:.2f} |')
    violations = sum(s['bound_violations'] for s in summary)
    lines += ['', f'Runs faster than their lower bound: {violations}.']
    if HYBRID in behaviours:
        lines += ['', '## The hybrid against history following and back-tracking', '']
        lines += _paired_lines(rows, zones)
    if figures:
        lines += ['', '## Figures', '', '![Success rate](success.png)', '',
                  '![Median consensus time](median_time.png)', '',
                  '![Consensus times](times_box.png)']
    lines += ['', '## Files', '',
              '`runs.csv` (one row per run), `summary.csv` (the table above), `runs.jsonl` '
              '(the results as they finished; a rerun with the same `--out` skips them).',
              'An arena reruns alone: `consensus-batch generate --seed SEED --zones FRACTION '
              '--out DIR`, then `consensus-batch run DIR/arena_s<SEED>_z<BP>.yaml '
              '--behaviour BEHAVIOUR`.']
    return '\n'.join(lines) + '\n'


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
            if 'backtracking_arenas' not in p:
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
    written = {'runs': write_csv(rows, out_dir / 'runs.csv', RUN_COLUMNS),
               'summary': write_csv(summary, out_dir / 'summary.csv', SUMMARY_COLUMNS)}
    if figures:
        written['success'] = plot_success(summary, out_dir / 'success.png')
        written['median_time'] = plot_median_time(summary, out_dir / 'median_time.png')
        written['times_box'] = plot_times_box(rows, out_dir / 'times_box.png')
    report = out_dir / 'report.md'
    report.write_text(markdown(rows, summary, facts, settings, seed, figures), encoding='utf-8')
    written['report'] = report
    return written


__all__ = ['DEFAULT_BEHAVIOURS', 'DEFAULT_RUNS', 'DEFAULT_ZONES', 'load_results',
           'lower_bound', 'make_tasks', 'markdown', 'min_travel_time', 'paired', 'run_study',
           'run_task', 'settings_dict', 'StudyError', 'summarise', 'Task', 'write_report']
