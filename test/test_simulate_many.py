"""
Tests of many arenas stepped as one array problem (``vectorised.simulate_many``).

Each arena of a batch must give the run it gives alone, bit for bit: the
per-agent path's (``batch.simulate``) and the vectorised path's on its own.
The batches mix arenas that stop early with arenas that run to the last
step, so arenas leave the batch while others go on, and mix fleet sizes.
No ROS.
"""

from consensus_agent.scenario_loader import scenario_from_dict
from consensus_sim.batch import simulate
from consensus_sim.contacts import SAFE_OPTIONS
from consensus_sim.study_runs import resolve, Task
from consensus_sim.sweep import Variant
from consensus_sim.vectorised import (batch_signature, simulate_many, simulate_vectorised,
                                      SUPPORTED_BEHAVIOURS)
import numpy as np
import pytest


def study_arena(seed, fraction, sets=(), robots=None):
    """Return the study's arena of ``seed`` at ``fraction`` (``robots`` per arena)."""
    run = resolve(Task(seed, fraction, 'backtracking', Variant(robots, tuple(sets))))
    return scenario_from_dict(run.scenario, run.scenario['name'])


def assert_bit_equal(a, b):
    """Assert that two RunResults are the same run: every record, to the bit."""
    assert a.scenario.name == b.scenario.name
    assert a.states.shape == b.states.shape, (a.scenario.name, a.steps, b.steps)
    assert np.array_equal(a.states, b.states), a.scenario.name
    assert np.array_equal(a.modes, b.modes), a.scenario.name
    assert np.array_equal(a.heard, b.heard), a.scenario.name
    assert a.heard.dtype == b.heard.dtype == np.int16
    assert a.outcome == b.outcome, a.scenario.name
    assert a.extra['collision_points'] == b.extra['collision_points']
    assert a.extra['contact_events'] == b.extra['contact_events']


#: Six-robot study arenas: at 10 % most back-tracking runs go to the last step,
#: at 3 % most stop early; seed 2 at 3 % and seed 0 at 10 % make a pair of each.
ARENAS = ((0, 0.03), (0, 0.10), (1, 0.05), (2, 0.03), (2, 0.10), (3, 0.05))


@pytest.fixture(scope='module')
def arenas():
    """Return the six-robot study arenas of ARENAS."""
    return [study_arena(seed, fraction) for seed, fraction in ARENAS]


@pytest.mark.slow
@pytest.mark.parametrize('behaviour', SUPPORTED_BEHAVIOURS)
def test_each_arena_of_a_batch_is_the_run_it_is_alone(arenas, behaviour):
    got = simulate_many(arenas, behaviour)
    assert len(got) == len(arenas)
    for scenario, result in zip(arenas, got):
        assert_bit_equal(simulate(scenario, behaviour), result)
        assert result.extra['path'] == 'vectorised'
    # Arenas left the batch at different steps while others went on.
    assert len({r.steps for r in got}) > 1


def test_a_batch_mixes_fleet_sizes_and_keeps_each_arenas_links():
    # 6 and 20 robots (random links on the large arena), and early stops at different steps.
    mixed = [study_arena(4, 0.05), study_arena(0, 0.05, robots=20), study_arena(5, 0.03)]
    assert len({batch_signature(s) for s in mixed}) == 1
    got = simulate_many(mixed, 'history_backtrack')
    assert [r.states.shape[1] for r in got] == [6, 20, 6]
    for scenario, result in zip(mixed, got):
        assert_bit_equal(simulate_vectorised(scenario, 'history_backtrack'), result)
    assert_bit_equal(simulate(mixed[1], 'history_backtrack'), got[1])


@pytest.mark.slow
def test_a_batch_with_the_safe_options_is_each_run_alone():
    # The rear laser's guard casts rear scans arena by arena.
    safe = [study_arena(seed, fraction, SAFE_OPTIONS)
            for seed, fraction in ((123, 0.05), (81, 0.05), (7, 0.10))]
    for behaviour in ('backtracking', 'history_backtrack'):
        for scenario, result in zip(safe, simulate_many(safe, behaviour)):
            assert_bit_equal(simulate(scenario, behaviour), result)


def test_pass_through_contacts_steps_and_seeds_per_arena():
    passing = [study_arena(9, fraction, [('arena.contacts', 'pass_through')])
               for fraction in (0.05, 0.10)]
    got = simulate_many(passing, 'backtracking', steps=600, early_stop=False, seeds=[11, 12])
    assert [r.seed for r in got] == [11, 12]
    assert [r.steps for r in got] == [600, 600]
    for scenario, result in zip(passing, got):
        alone = simulate(scenario, 'backtracking', steps=600, early_stop=False, seed=result.seed)
        assert_bit_equal(alone, result)
    # Robots of these arenas pass through one another: contacts happen and are kept apart.
    assert sum(r.outcome.collisions for r in got) > 0
    lasers_off = simulate_many(passing, 'history', steps=300, lasers=False)
    for scenario, result in zip(passing, lasers_off):
        assert_bit_equal(simulate(scenario, 'history', steps=300, lasers=False), result)


def test_a_batch_refuses_what_it_cannot_share_and_names_the_scenario():
    plain = study_arena(0, 0.05)
    other = study_arena(1, 0.05, [('consensus.b1', 7)])
    with pytest.raises(ValueError, match=other.name):
        simulate_many([plain, other], 'backtracking')
    with pytest.raises(ValueError, match='laser.mount'):
        simulate_many([plain, study_arena(2, 0.05, [('laser.mount', [5.0, 0.0, 0.0])])],
                      'backtracking')
    with pytest.raises(ValueError, match='unknown behaviour'):
        simulate_many([plain], 'nonsense')
    with pytest.raises(ValueError, match='one seed per scenario'):
        simulate_many([plain], 'backtracking', seeds=[1, 2])
    with pytest.raises(ValueError, match='steps must be >= 1'):
        simulate_many([plain], 'backtracking', steps=0)
    assert simulate_many([], 'backtracking') == []


def test_a_batch_in_numpy_kernels_is_each_run_alone(monkeypatch):
    # Without the compiled kernels each arena casts its own scans (no joint cast).
    monkeypatch.setenv('CONSENSUS_KERNELS', 'numpy')
    few = [study_arena(seed, 0.05) for seed in (0, 1, 2)]
    for scenario, result in zip(few, simulate_many(few, 'history', steps=300)):
        assert_bit_equal(simulate(scenario, 'history', steps=300), result)


def test_the_contact_screen_never_clears_an_arena_with_a_candidate_pair(monkeypatch):
    # Every step of a batch: an arena the screen clears has no pair in its solver's
    # broad phase (so skipping its solver changes nothing), and both cases occur.
    from consensus_sim import vectorised
    from consensus_sim.contacts import Motion
    seen = {'cleared': 0, 'pairs': 0}
    real = vectorised._ContactScreen.flagged
    made = []
    real_init = vectorised._ContactScreen.__init__

    def init(self, live):
        real_init(self, live)
        self.live = list(live)
        made.append(self)

    def flagged(self, state, v_next, period):
        out = real(self, state, v_next, period)
        for a, arena in enumerate(self.live):
            sl = arena.active
            motion = Motion.from_states(state[sl], v_next[sl], np.zeros(arena.n), period)
            pairs = len(arena.solver._robot_pairs(motion)[0]) + \
                len(arena.solver._static_pairs(motion)[0])
            assert out[a] or not pairs
            seen['cleared'] += int(not out[a])
            seen['pairs'] += int(pairs > 0)
        return out

    monkeypatch.setattr(vectorised._ContactScreen, '__init__', init)
    monkeypatch.setattr(vectorised._ContactScreen, 'flagged', flagged)
    # Arena 0 at 3 % stops at step 699, the others run on.
    crowded = [study_arena(0, 0.03), study_arena(0, 0.10), study_arena(9, 0.05),
               study_arena(9, 0.10)]
    simulate_many(crowded, 'backtracking', steps=1000)
    assert len(made) > 1                        # rebuilt when arenas left the batch
    assert seen['cleared'] > 1000 and seen['pairs'] > 100, seen    # measured: 3074 and 625
