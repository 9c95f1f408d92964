"""
A study's runs stepped together: one engine task's runs as one array problem.

``study_runs.execute_many`` runs a task's runs through
``paths.simulate_batch``; every row must be the one ``execute`` gives the run
alone (timing aside), on the local pool and on a Dask cluster, and an error
must stay the failing run's own row.
"""

import dataclasses
import json

from consensus_sim import kernels, paths, study, study_runs, vectorised
from consensus_sim.engines import apply_all, Batchable, LocalEngine
from consensus_sim.study import batch_order, make_tasks, resolve_all, run_study, without_timing
from consensus_sim.study_runs import execute, execute_many
import pytest

#: 12 runs: two behaviours on three arenas at two fractions, some reaching the step limit.
OPTIONS = {'runs': 3, 'zones': [0.03, 0.10], 'behaviours': ['backtracking', 'history_backtrack'],
           'steps': 600, 'progress': None}


def _runs():
    tasks = make_tasks(OPTIONS['runs'], OPTIONS['zones'], OPTIONS['behaviours'])
    return resolve_all(tasks, study.GeneratorOptions(), OPTIONS['steps'])


def test_batch_order_puts_each_behaviour_together_in_first_seen_order():
    runs = _runs()
    ordered = batch_order(runs)
    assert sorted(r.key for r in ordered) == sorted(r.key for r in runs)
    behaviours = [r.task.behaviour for r in ordered]
    assert behaviours == ['backtracking'] * 6 + ['history_backtrack'] * 6
    # Within a behaviour the runs keep the study's order.
    assert [r.key for r in ordered[:6]] == [r.key for r in runs if r.task.behaviour ==
                                            'backtracking']


def test_auto_batch_steps_long_studies_in_tasks_of_up_to_32():
    assert study.auto_batch(2400, 2, study.MANY_BATCH, study.MANY_TASKS_PER_WORKER) == 32
    assert study.auto_batch(120, 2, study.MANY_BATCH, study.MANY_TASKS_PER_WORKER) == 15
    assert study.auto_batch(6, 2, study.MANY_BATCH, study.MANY_TASKS_PER_WORKER) == 1


def test_execute_many_gives_each_run_the_row_it_gives_alone(monkeypatch):
    runs = batch_order(_runs())
    calls = []
    real = vectorised.simulate_many

    def counting(scenarios, behaviour, **kwargs):
        calls.append((behaviour, len(scenarios)))
        return real(scenarios, behaviour, **kwargs)

    monkeypatch.setattr(vectorised, 'simulate_many', counting)
    together = execute_many(runs)
    assert calls == [('backtracking', 6), ('history_backtrack', 6)]
    alone = [execute(run) for run in runs]
    assert [without_timing(r) for r in together] == [without_timing(r) for r in alone]
    assert all(r['error'] is None for r in together)
    # Some runs stopped early and some ran to the step limit: arenas left the batch.
    assert len({r['steps_run'] for r in together}) > 2
    # The group's time is shared equally among its runs.
    assert len({r['wall_s'] for r in together[:6]}) == 1


def test_a_failing_group_is_run_again_run_by_run_and_a_bad_run_is_its_own_row(monkeypatch):
    runs = batch_order(_runs())[:5]
    bad = dict(runs[2].scenario, consensus=dict(runs[2].scenario['consensus'], b1=-1))
    broken = dataclasses.replace(runs[2], scenario=bad)
    runs[2] = broken

    def fails(*args, **kwargs):
        raise RuntimeError('the batch broke')

    monkeypatch.setattr(study_runs, 'simulate_batch', fails)
    rows = execute_many(runs)
    assert 'consensus.b1' in rows[2]['error'] and rows[2]['key'] == broken.key
    others = [k for k in range(5) if k != 2]
    assert [without_timing(rows[k]) for k in others] == \
        [without_timing(execute(runs[k])) for k in others]
    assert all(rows[k]['error'] is None for k in others)


def test_apply_all_takes_many_only_for_several_items():
    seen = []
    fn = Batchable(lambda x: ('one', x), lambda xs: seen.append(xs) or [('many', x) for x in xs])
    assert apply_all(fn, [1]) == [('one', 1)]
    assert apply_all(fn, [1, 2]) == [('many', 1), ('many', 2)] and seen == [[1, 2]]
    assert apply_all(lambda x: x + 1, [1, 2]) == [2, 3]


@pytest.mark.parametrize('jobs', [1, 2])
def test_a_study_in_tasks_of_six_equals_the_study_run_by_run(tmp_path, jobs):
    together, facts = run_study(tmp_path / 'together', engine=LocalEngine(jobs), batch=6,
                                **OPTIONS)
    assert facts['batch'] == 6 and facts['failed'] == 0
    alone, facts = run_study(tmp_path / 'alone', engine=LocalEngine(jobs), batch=1,
                             runner=execute, **OPTIONS)
    assert facts['batch'] == 1
    assert [without_timing(r) for r in together] == [without_timing(r) for r in alone]
    assert [r['key'] for r in together] == [r['key'] for r in alone]
    assert len((tmp_path / 'together' / 'runs.jsonl').read_text().splitlines()) == 12


def _warmed_up() -> bool:
    """Return whether this process has loaded the batched laser and avoidance kernels."""
    import sys
    from consensus_agent.compiled import jit
    if 'consensus_sim.vectorised' not in sys.modules:
        return False
    from consensus_agent.avoidance_kernels import _avoid_rows
    return all(bool(jit(f).signatures) for f in (kernels._cast_scan, _avoid_rows))


def test_a_dask_study_in_tasks_of_six_equals_the_local_study_run_by_run(tmp_path):
    # The workers start with the simulator's preload: warm before any task.
    distributed = pytest.importorskip('distributed')
    from consensus_sim.engines import DaskEngine
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host='127.0.0.1',
                                  preload=['consensus_sim.dask_worker']) as local, \
            distributed.Client(local, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60)
        if kernels.use_compiled():
            assert list(client.run(_warmed_up).values()) == [True, True]
        dasked, facts = run_study(tmp_path / 'dask', engine=DaskEngine(client=client), batch=6,
                                  **OPTIONS)
    assert facts['engine'].startswith('a Dask cluster') and facts['batch'] == 6
    alone, _ = run_study(tmp_path / 'alone', batch=1, runner=execute, **OPTIONS)
    assert [without_timing(r) for r in dasked] == [without_timing(r) for r in alone]


def test_simulate_batch_runs_small_groups_one_by_one(monkeypatch):
    runs = batch_order(_runs())
    scenarios = [study_runs._scenario(json.dumps(r.scenario, sort_keys=True))[0]
                 for r in runs[:3]]
    calls = []
    monkeypatch.setattr(vectorised, 'simulate_many',
                        lambda *a, **k: calls.append(a) or pytest.fail('batched'))
    got = paths.simulate_batch(scenarios, ['backtracking'] * 3, steps=100)
    assert calls == [] and [r.extra['path'] for r in got] == ['agents'] * 3


def test_simulate_batch_cuts_a_group_at_many_robots():
    assert paths._by_robots([0, 1, 2, 3], [600, 400, 100, 2000]) == [[0, 1], [2], [3]]
    assert paths._by_robots([5, 6, 7], [6, 6, 6]) == [[5, 6, 7]]
