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


def test_every_stage_sets_only_known_options():
    stages = cs.stages(200, 30, 20)
    assert {'tune', 'tune_margin', 'tune_turns', 'hybrid_safe', 'hybrid_turns'} <= set(stages)
    for args in stages.values():
        sets = [args[i + 1] for i, a in enumerate(args) if a == '--set']
        for item in sets:
            field = item.split('=')[0]
            assert field in ('avoidance.clearance', 'laser.rear', 'arena.contacts',
                             'avoidance.margin', 'avoidance.other_way',
                             'avoidance.turn_guard'), item


def test_the_chosen_variant_is_the_safe_options():
    row = dict(item.split('=') for item in cs.SAFE_SET)
    row = {k: ('True' if v == 'true' else v) for k, v in row.items()}
    assert cs.variant_of(row) == cs.CHOSEN
    assert cs.SAFE_SET == ('avoidance.clearance=2', 'laser.rear=true', 'avoidance.margin=0.1')


def _row(success, contacts, zones=0.05):
    return {'behaviour': cs.HYBRID, 'zones': str(zones), 'success': str(success),
            'time_s': '70.0', 'time_ratio': '1.05', 'collisions': str(contacts),
            'contacts_robot': str(contacts), 'contacts_obstacle': '0', 'contacts_wall': '0',
            'avoidance.clearance': '2', 'laser.rear': 'True'}


def test_the_targets_are_met_only_when_all_three_are():
    variant = 'solid, clearance 2 + rear laser'
    good = [_row(True, 0)] * 199 + [_row(False, 0)]          # 99.5 %, no contact
    assert cs.targets(cs.grouped(good), variant)[-1].endswith('| yes |')
    touchy = [_row(True, 0)] * 190 + [_row(True, 11)] * 10     # 0.55 contacts per run
    assert cs.targets(cs.grouped(touchy), variant)[-1].endswith('| **no** |')
    failing = [_row(True, 0)] * 198 + [_row(False, 0)] * 2     # 99.0 % < 99.5 %
    assert cs.targets(cs.grouped(failing), variant)[-1].endswith('| **no** |')
