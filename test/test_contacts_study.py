"""The contacts study's naming of variants, its stages and its targets, without running it."""

from consensus_sim import contacts_study as cs


def test_variants_are_named_by_their_options():
    assert cs.variant_of({'arena.contacts': 'pass_through'}) == 'pass-through'
    assert cs.variant_of({}) == 'solid, literal'
    assert cs.variant_of({'avoidance.clearance': '0', 'laser.rear': 'False'}) == 'solid, literal'
    assert cs.variant_of({'avoidance.clearance': '2', 'laser.rear': 'True'}) == \
        'solid, clearance 2 + rear laser'
    assert cs.variant_of({'avoidance.clearance': '2', 'laser.rear': 'True',
                          'avoidance.other_way': 'True', 'avoidance.turn_guard': 'True'}) == \
        'solid, clearance 2 + rear laser + other way + turn guard'
    assert cs.variant_of({'avoidance.turn_guard': 'True'}) == 'solid, turn guard'
    assert cs.variant_of({'avoidance.margin': '0.1', 'avoidance.commit_turn': 'True',
                          'consensus.backtrack_growth': '2'}) == \
        'solid, margin 0.1 + committed turn + back-track growth 2'
    assert cs.variant_of({'avoidance.commit_turn': 'False'}) == 'solid, literal'
    assert cs.variant_of({'avoidance.margin': '0.1', 'avoidance.goal_bound': 'True'}) == \
        'solid, margin 0.1 + goal bound'
    assert cs.variant_of({'avoidance.goal_bound': 'False'}) == 'solid, literal'


def test_every_stage_sets_only_known_options():
    stages = cs.stages(200, 30, 20)
    assert {'tune', 'tune_margin', 'tune_turns', 'tune_growth', 'tune_commit',
            'confirm_commit', 'hybrid_safe', 'hybrid_turns'} <= set(stages)
    confirm = stages['confirm_commit']
    assert confirm[confirm.index('--seed') + 1] == '3000'
    assert confirm.count('avoidance.commit_turn=false,true') == 1
    assert not any(a == 'avoidance.commit_turn=true' for a in confirm)
    # The stages measured before the goal bound keep the set they were measured with.
    assert 'avoidance.goal_bound=true' in cs.SAFE_SET
    assert not any(a.startswith('avoidance.goal_bound') for a in confirm)
    for name in ('hybrid_goal', 'confirm_goal', 'unseen_goal', 'other_goal'):
        args = stages[name]
        assert args.count('avoidance.goal_bound=false,true') == 1, name
        assert all(item in args for item in cs.GROWTH_SET), name
    assert stages['confirm_goal'][stages['confirm_goal'].index('--seed') + 1] == '1000'
    assert stages['unseen_goal'][stages['unseen_goal'].index('--seed') + 1] == '3000'
    assert '--seed' not in stages['hybrid_goal']
    for args in stages.values():
        sets = [args[i + 1] for i, a in enumerate(args) if a == '--set']
        for item in sets:
            field = item.split('=')[0]
            assert field in ('avoidance.clearance', 'laser.rear', 'arena.contacts',
                             'avoidance.margin', 'avoidance.other_way',
                             'avoidance.turn_guard', 'consensus.backtrack_growth',
                             'avoidance.commit_turn', 'avoidance.goal_bound'), item


def test_the_chosen_variant_is_the_safe_options():
    from consensus_sim.contacts import SAFE_OPTIONS
    assert len(cs.SAFE_SET) == len(SAFE_OPTIONS)
    assert 'avoidance.margin=0.1' in cs.SAFE_SET and 'laser.rear=true' in cs.SAFE_SET
    name = cs.chosen_variant()
    assert name.startswith('solid, clearance 2 + margin 0.1 + rear laser'), name
    assert name.endswith('back-track growth 2 + goal bound'), name
    assert cs.variant_of({'avoidance.clearance': '2', 'consensus.backtrack_growth': '2'}) == \
        'solid, clearance 2 + back-track growth 2'


def _row(success, contacts, zones=0.05):
    return {'behaviour': cs.HYBRID, 'zones': str(zones), 'success': str(success),
            'time_s': '70.0', 'time_ratio': '1.05', 'collisions': str(contacts),
            'contacts_robot': str(contacts), 'contacts_obstacle': '0', 'contacts_wall': '0',
            'avoidance.clearance': '2', 'laser.rear': 'True'}


def test_the_targets_are_met_only_when_all_three_are():
    variant = 'solid, clearance 2 + rear laser'         # what _row names
    good = [_row(True, 0)] * 199 + [_row(False, 0)]          # 99.5 %, no contact
    assert cs.targets(cs.grouped(good), variant)[-1].endswith('| yes |')
    touchy = [_row(True, 0)] * 190 + [_row(True, 11)] * 10     # 0.55 contacts per run
    assert cs.targets(cs.grouped(touchy), variant)[-1].endswith('| **no** |')
    failing = [_row(True, 0)] * 198 + [_row(False, 0)] * 2     # 99.0 % < 99.5 %
    assert cs.targets(cs.grouped(failing), variant)[-1].endswith('| **no** |')


def test_the_report_counts_the_arenas_of_whichever_stages_ran(tmp_path):
    import csv
    rows = [dict(_row(True, 0, zones), seed=str(seed)) for seed in range(3)
            for zones in (0.03, 0.05, 0.10)]
    (tmp_path / 'hybrid_safe').mkdir()
    with open(tmp_path / 'hybrid_safe' / 'runs.csv', 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    text = cs.report(tmp_path, list(cs.stages(3, 1, 1))).read_text()
    assert 'The hybrid on 3 arenas per zone fraction, the other behaviours on -.' in text


def test_a_run_in_two_stages_counts_once(tmp_path):
    # hybrid_safe and hybrid_goal's goal-bound half run the same scenarios: the
    # same keys, which the study's table must not count twice.
    import csv
    rows = [dict(_row(seed != 0, 0), seed=str(seed), key='k%d' % seed) for seed in range(4)]
    for stage in ('hybrid_safe', 'hybrid_goal'):
        (tmp_path / stage).mkdir()
        with open(tmp_path / stage / 'runs.csv', 'w', newline='') as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    text = cs.report(tmp_path, list(cs.stages(4, 1, 1))).read_text()
    line = [x for x in text.splitlines() if x.startswith('| history_backtrack | 5% |')]
    assert len(line) == 1 and '| 4 | 75.0% |' in line[0], line
