"""Tests of the Monte Carlo study: the lower bound, resuming, the report and the CLI."""

import csv
import json
import math

from consensus_agent.behaviours import HYBRID
from consensus_agent.scenario_loader import load_scenario
from consensus_sim import study
from consensus_sim.batch import simulate
from consensus_sim.cli import main
from consensus_sim.generator import GeneratorOptions
from consensus_sim.study import (lower_bound, make_tasks, min_travel_time, paired, run_study,
                                 run_task, StudyError, summarise, Task, Variant,
                                 without_timing, write_report)
import numpy as np
import pytest

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
FAST = {'runs': 1, 'zones': [0.03], 'behaviours': ['memoryless', 'history'], 'jobs': 1,
        'steps': 40, 'progress': None}


# --- the lower bound ------------------------------------------------------------------------

def test_min_travel_time_profiles():
    v, a, d = 10.0, 2.5, 12.5
    assert min_travel_time(0.0, v, a, d) == 0.0
    # Trapezoid: 20 px to reach v_max, 4 px to brake, the rest at v_max.
    assert min_travel_time(124.0, v, a, d) == pytest.approx(4.0 + 0.8 + 10.0)
    # Triangle: the peak speed is never reached.
    peak = math.sqrt(2.0 * 12.0 * a * d / (a + d))
    assert min_travel_time(12.0, v, a, d) == pytest.approx(peak / a + peak / d)
    # Continuous where the two profiles meet; without braking it is shorter.
    assert min_travel_time(24.0, v, a, d) == pytest.approx(4.0 + 0.8)
    assert min_travel_time(24.0 - 1e-9, v, a, d) == pytest.approx(4.8)
    assert min_travel_time(20.0, v, a) == pytest.approx(4.0)
    assert min_travel_time(5.0, v, a) == pytest.approx(2.0)
    assert min_travel_time(120.0, v, a) == pytest.approx(14.0)
    times = [min_travel_time(x, v, a, d) for x in np.linspace(0.0, 500.0, 200)]
    assert all(t2 > t1 for t1, t2 in zip(times, times[1:]))


@pytest.mark.parametrize('distance', [3.0, 24.0, 60.0, 333.0])
def test_min_travel_time_is_not_beaten_by_a_bang_bang_drive(distance):
    """Full acceleration, then full braking at the last moment, in small steps."""
    v_max, a, d, dt = 10.0, 2.5, 12.5, 1e-3
    x = v = t = 0.0
    while True:
        if v * v / (2.0 * d) >= distance - x:   # must brake now to stop in time
            v = max(v - d * dt, 0.0)
            if v == 0.0:
                break
        else:
            v = min(v + a * dt, v_max)
        x += v * dt
        t += dt
    assert t >= min_travel_time(distance, v_max, a, d) - 2e-3
    assert t == pytest.approx(min_travel_time(distance, v_max, a, d), rel=0.01, abs=0.01)


def test_lower_bound_counts_startup_and_the_farthest_agent():
    scenario = load_scenario('open_arena')
    start = np.array([(r.x, r.y) for r in scenario.robots])
    assert lower_bound(scenario, start) == pytest.approx(10 * 0.2)
    moved = start.copy()
    moved[3] += (0.0, 124.0)
    moved[1] += (5.0, 0.0)
    assert lower_bound(scenario, moved) == pytest.approx(2.0 + 4.0 + 0.8 + 10.0)


def test_lower_bound_is_below_every_successful_run():
    checked = 0
    for task in (Task(0, 0.03, 'history'), Task(2, 0.05, HYBRID)):
        row = run_task(task)
        assert row['success']
        assert row['lower_bound_s'] <= row['time_s'] and row['time_ratio'] >= 1.0
        checked += 1
    scenario = load_scenario('false_consensus')
    result = simulate(scenario, HYBRID)
    assert result.outcome.reached
    assert lower_bound(scenario, result.states[-1, :, :2]) <= result.outcome.time_s


@pytest.mark.slow
def test_lower_bound_is_below_every_successful_run_of_a_small_study(tmp_path):
    rows, _ = run_study(tmp_path, runs=4, zones=[0.03, 0.10],
                        behaviours=['backtracking', 'history', HYBRID, 'memoryless'], jobs=2,
                        progress=None)
    good = [r for r in rows if r['success']]
    assert len(good) >= 12
    assert all(r['lower_bound_s'] <= r['time_s'] for r in good)
    assert all(s['bound_violations'] == 0 for s in summarise(rows))


# --- running, resuming -----------------------------------------------------------------------

def test_tasks_go_arena_by_arena():
    tasks = make_tasks(2, [0.03, 0.05], ['a', 'b'], seed=10)
    assert [(t.seed, t.zones, t.behaviour) for t in tasks[:4]] == [
        (10, 0.03, 'a'), (10, 0.03, 'b'), (10, 0.05, 'a'), (10, 0.05, 'b')]
    assert len(tasks) == 8 and tasks[-1].label == ('arena_s11_z0500', 'b', Variant())
    swept = make_tasks(1, [0.03], ['a'], variants=[Variant(None, (('consensus.b1', 5),)),
                                                   Variant(8)])
    assert [t.scenario for t in swept] == ['arena_s0_z0300', 'large_8_s0_z0300']


def _keys(out):
    """Return the keys of the complete lines of runs.jsonl, in order."""
    keys = []
    for line in (out / 'runs.jsonl').read_text().splitlines():
        try:
            keys.append(json.loads(line)['key'])
        except ValueError:
            continue            # the line cut short
    return keys


def test_resume_skips_finished_runs(tmp_path, monkeypatch):
    out = tmp_path / 'study'
    rows, facts = run_study(out, **FAST)
    assert {k: facts[k] for k in ('tasks', 'skipped', 'ran', 'failed', 'jobs')} == {
        'tasks': 2, 'skipped': 0, 'ran': 2, 'failed': 0, 'jobs': 1}
    assert facts['engine'] == 'this process' and facts['env']['numpy'] == np.__version__
    assert [r['behaviour'] for r in rows] == ['memoryless', 'history']
    assert len(_keys(out)) == 2 and len(set(_keys(out))) == 2

    calls = []
    real = study.execute

    def counting(run):
        calls.append(run.task.label[:2])
        return real(run)

    monkeypatch.setattr(study, 'execute', counting)
    again, facts = run_study(out, **FAST)
    assert calls == [] and facts['ran'] == 0 and facts['skipped'] == 2
    assert again == rows
    # A bigger study in the same directory runs only what is new.
    bigger = dict(FAST, runs=2, behaviours=['memoryless', 'history', HYBRID])
    more, facts = run_study(out, **bigger)
    assert facts['ran'] == 4 and len(more) == 6
    assert sorted(calls) == sorted([('arena_s0_z0300', HYBRID), ('arena_s1_z0300', HYBRID),
                                    ('arena_s1_z0300', 'memoryless'),
                                    ('arena_s1_z0300', 'history')])
    assert len(_keys(out)) == 6 == len(set(_keys(out)))
    # A line cut short by an interruption is run again, and written once.
    text = (out / 'runs.jsonl').read_text()
    (out / 'runs.jsonl').write_text(text[:-40])
    calls.clear()
    _, facts = run_study(out, **bigger)
    assert facts['ran'] == 1 and len(calls) == 1
    assert sorted(set(_keys(out))) == sorted(r['key'] for r in more)


def test_a_directory_of_other_settings_keeps_them_apart(tmp_path):
    rows, _ = run_study(tmp_path, **FAST)
    other, facts = run_study(tmp_path, **dict(FAST, steps=41))
    assert facts['ran'] == 2 and facts['skipped'] == 0
    assert all(r['steps_run'] == 41 for r in other)
    assert {r['key'] for r in other}.isdisjoint(r['key'] for r in rows)
    third, facts = run_study(tmp_path, **dict(FAST, options=GeneratorOptions(obstacles=3)))
    assert facts['ran'] == 2 and {r['key'] for r in third}.isdisjoint(
        {r['key'] for r in rows + other})
    # Back to the first settings: nothing runs, and its rows come back unmixed.
    again, facts = run_study(tmp_path, **FAST)
    assert facts['ran'] == 0 and again == rows
    assert json.loads((tmp_path / 'study.json').read_text())['steps'] == 40


@pytest.mark.parametrize('changes, message', [
    ({'runs': 0}, 'runs'), ({'behaviours': ['flocking']}, 'behaviours'),
    ({'zones': [0.0]}, 'zones'), ({'zones': []}, 'zones')])
def test_bad_studies_are_refused(tmp_path, changes, message):
    with pytest.raises(StudyError, match=message):
        run_study(tmp_path, **dict(FAST, **changes))


def test_the_pool_gives_the_same_rows(tmp_path):
    alone, _ = run_study(tmp_path / 'one', **FAST)
    pooled, facts = run_study(tmp_path / 'two', **dict(FAST, jobs=2))
    assert [without_timing(r) for r in alone] == [without_timing(r) for r in pooled]
    assert facts['jobs'] == 2 and facts['engine'] == 'a local pool of 2 processes'
    batched, facts = run_study(tmp_path / 'three', **dict(FAST, jobs=2, batch=2))
    assert [without_timing(r) for r in alone] == [without_timing(r) for r in batched]
    assert facts['batch'] == 2


# --- summaries and the report -----------------------------------------------------------------

def row(scenario, behaviour, success, time_s=None, zones=0.05, false=False, backtracks=0):
    """Return a synthetic result row."""
    return {'scenario': scenario, 'seed': int(scenario[1:]), 'zones': zones,
            'behaviour': behaviour, 'success': success, 'reached': success,
            'false_consensus': false, 'time_s': time_s,
            'lower_bound_s': None if time_s is None else time_s / 2.0,
            'time_ratio': None if time_s is None else 2.0, 'backtracks': backtracks,
            'collisions': 1, 'wall_s': 0.5}


SYNTHETIC = [
    row('a0', 'history', True, 100.0), row('a0', HYBRID, True, 100.0),
    row('a0', 'backtracking', True, 200.0, backtracks=4),
    row('a1', 'history', True, 80.0), row('a1', HYBRID, True, 96.0),
    row('a1', 'backtracking', False),
    row('a2', 'history', False, false=True), row('a2', HYBRID, True, 90.0),
    row('a2', 'backtracking', True, 150.0, backtracks=2),
    row('a3', 'history', True, 60.0), row('a3', HYBRID, False),
    row('a3', 'backtracking', True, 120.0),
]


def test_the_summary_gives_contacts_per_run_by_quantile_and_kind():
    rows = [dict(row('a%d' % k, HYBRID, True, 60.0), collisions=c, contacts_robot=c,
                 contacts_obstacle=0, contacts_wall=0) for k, c in enumerate([0] * 8 + [3, 7])]
    rows[0].update(collisions=2, contacts_robot=0, contacts_wall=2)
    (s,) = summarise(rows)
    assert s['collisions_per_run'] == pytest.approx(1.2)
    assert s['contacts_median'] == 0.0
    assert s['contacts_p90'] == pytest.approx(np.percentile([0] * 7 + [2, 3, 7], 90))
    assert (s['contacts_robot_per_run'], s['contacts_obstacle_per_run'],
            s['contacts_wall_per_run']) == (pytest.approx(1.0), 0.0, pytest.approx(0.2))
    # Rows without the counts by kind (results older than them): no number, not a zero.
    (old,) = summarise([row('a0', HYBRID, True, 60.0)])
    assert old['contacts_robot_per_run'] is None and old['collisions_per_run'] == 1.0


def test_summary_and_paired_comparison():
    summary = {s['behaviour']: s for s in summarise(SYNTHETIC)}
    assert summary['history']['success_rate'] == 0.75
    assert summary['history']['false_consensus'] == 1
    assert summary['history']['time_median_s'] == 80.0
    assert summary['backtracking']['backtracks_mean'] == 1.5
    assert summary[HYBRID]['time_p90_s'] == pytest.approx(np.percentile([100, 96, 90], 90))
    assert summary[HYBRID]['ratio_median'] == 2.0
    assert summary[HYBRID]['collisions_per_run'] == 1.0
    p = paired(SYNTHETIC)
    assert (p['history_arenas'], p['hybrid_ok_there']) == (3, 2)
    assert p['median_history_s'] == 90.0 and p['median_hybrid_s'] == 98.0
    assert p['median_ratio'] == pytest.approx(98.0 / 90.0)
    assert p['ratio_max_per_arena'] == pytest.approx(1.2)
    assert p['identical_time'] == 1
    assert (p['false_history'], p['hybrid_ok_where_false']) == (1, 1)
    assert p['hybrid_rate'] == 0.75 and p['backtracking_rate'] == 0.75
    assert p['backtracking_arenas'] == 3 and p['hybrid_ok_where_backtracking'] == 2
    assert p['hybrid_failures_where_backtracking'] == ['a3']
    assert paired(SYNTHETIC, zones=0.03) == paired([])
    assert paired([r for r in SYNTHETIC if r['behaviour'] != 'history']).keys() == {
        'backtracking_common', 'hybrid_rate', 'backtracking_rate', 'backtracking_arenas',
        'hybrid_ok_where_backtracking', 'hybrid_failures_where_backtracking'}


def test_report_files(tmp_path):
    rows, facts = run_study(tmp_path, **dict(FAST, behaviours=['history', HYBRID]))
    settings = study.settings_dict(GeneratorOptions(), 40)
    written = write_report(tmp_path, rows, facts, settings, seed=0)
    assert set(written) == {'runs', 'summary', 'success', 'median_time', 'times_box', 'report'}
    for name in ('success', 'median_time', 'times_box'):
        assert written[name].read_bytes()[:8] == PNG_MAGIC
    with written['runs'].open() as handle:
        runs = list(csv.DictReader(handle))
    assert len(runs) == 2 and tuple(runs[0]) == study.RUN_COLUMNS
    assert [r['key'] for r in runs] == [r['key'] for r in rows]
    assert all(r['robots'] == '6' and r['error'] == '' for r in runs)
    with written['summary'].open() as handle:
        assert len(list(csv.DictReader(handle))) == 2
    text = written['report'].read_text()
    assert text.startswith('# Monte Carlo study')
    assert '| history_backtrack | 3% |' in text and '![Success rate](success.png)' in text
    assert f'numpy {np.__version__}' in text and 'code version ' in text
    assert json.loads((tmp_path / 'study.json').read_text())['steps'] == 40


def test_cli_study(tmp_path, capsys):
    out = tmp_path / 'cli'
    argv = ['study', '--runs', '1', '--zones', '0.03', '--behaviours', 'memoryless,history',
            '--out', str(out), '--jobs', '1', '--steps', '40', '--no-figures']
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert '# Monte Carlo study' in captured.out
    assert '[1/2] arena_s0_z0300 memoryless' in captured.err
    assert not (out / 'success.png').exists() and (out / 'report.md').exists()
    assert main(argv + ['--quiet']) == 0
    assert '2 already done' in capsys.readouterr().err
    assert main(argv + ['--set', 'consensus.b1=0']) == 2
    assert 'consensus.b1: expected an integer >= 1' in capsys.readouterr().err


@pytest.mark.parametrize('bad', [['--zones', '0.7'], ['--zones', 'x'],
                                 ['--behaviours', 'history,flocking'], ['--runs', '0']])
def test_cli_study_refuses_bad_options(tmp_path, bad):
    with pytest.raises(SystemExit) as info:
        main(['study', '--out', str(tmp_path)] + bad)
    assert info.value.code == 2
