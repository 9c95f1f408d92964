"""
The avoidance options of ours, without ROS.

The clearance, the margin, the rear guard, the neighbours as obstacles, turning the other
way round, rule 1 guarding the turn, rule 1 committed to its turn, a laser off the robot's
centre and distances from the body edge.
"""

from dataclasses import replace
import math

from consensus_agent.avoidance import (avoid, AvoidanceResult, halt_reach, halt_side_after,
                                       rear_blocked, RULE_FRONT, RULE_HALT, RULE_NONE)
from consensus_agent.behaviours import Agent, AgentParams
from consensus_agent.laser import (beam_angles, centre_scan, has_offset, laser_origins,
                                   ranges_to_discs)
from consensus_agent.model import UnicycleState
from consensus_agent.scenario import AvoidanceParams
from consensus_agent.scenario_loader import (merged_scenario_dict, scenario_from_dict,
                                             ScenarioError)
from consensus_sim.bases import Bases
from consensus_sim.sweep import scenario_with
import numpy as np
import pytest

ANGLES = beam_angles(181, math.pi)


def test_clearance_adds_room_in_proportion_to_the_speed():
    params = AvoidanceParams()
    a = np.array([0.0, math.pi / 3])
    np.testing.assert_array_equal(halt_reach(a, params, 0.0, 1.0), [5.0, 5.0])   # paper's
    wide = replace(params, clearance=2.0)
    np.testing.assert_allclose(halt_reach(a, wide, 4.0, 0.5),
                               [5.0 + 4.0 + 1.0, 5.0 + 2.0 + 1.0])
    np.testing.assert_array_equal(halt_reach(a, wide, 0.0, 0.0), [5.0, 5.0])   # at rest
    scan = np.full(181, np.inf)
    scan[90] = 6.0                                         # 6 ahead
    assert not avoid(scan, ANGLES, 0.0, params, 0.0, 300.0, 0.0, 1.0).halt
    assert avoid(scan, ANGLES, 0.0, wide, 0.0, 300.0, 0.0, 1.0).halt
    assert not avoid(scan, ANGLES, 0.0, wide, 0.0, 300.0, 0.0, 0.2).halt


def test_the_margin_is_radii_added_to_rule_1_at_every_speed():
    centre = scenario_with('open_arena', (('avoidance.margin', 0.1),)).avoidance
    assert centre.halt_distance == pytest.approx(5.0 + 0.1 * 5.0) and centre.margin == 0.1
    edge = scenario_with('open_arena', (('avoidance.reference', 'edge'),
                                        ('avoidance.margin', 0.1))).avoidance
    assert edge.halt_distance == pytest.approx(5.0 + 5.0 + 0.5)
    assert scenario_with('open_arena', ()).avoidance.halt_distance == 5.0   # the paper's


def test_with_a_margin_a_robot_at_rest_does_not_set_off_into_what_it_touches():
    # Another robot touching straight ahead, between two beams: the nearest
    # beam, 0.5 deg off the contact, reads 5.0004 px.  At rest rule 1's reach
    # is the touching distance (5 px), so the paper's robot sets off and runs
    # into it; with a margin of 0.1 radius (0.5 px) it halts.
    angles = ANGLES + math.radians(0.5)
    ranges = np.asarray(ranges_to_discs(angles, 0.0, (0.0, 0.0), [(10.0, 0.0)], 5.0))
    assert 5.0 < ranges.min() < 5.001
    literal = avoid(ranges, angles, 0.0, AvoidanceParams(), 0.0, 300.0, 0.0, 0.0)
    assert not literal.halt
    margin = scenario_with('open_arena', (('avoidance.margin', 0.1),)).avoidance
    assert avoid(ranges, angles, 0.0, margin, 0.0, 300.0, 0.0, 0.0).halt


def test_rear_guard_sees_only_what_is_behind_within_reach():
    params = AvoidanceParams()
    rear = np.full(181, np.inf)
    assert not rear_blocked(rear, ANGLES, params)
    rear[90] = 6.0                                         # 6 straight behind
    assert not rear_blocked(rear, ANGLES, params, 0.0, 300.0, 0.0)
    assert rear_blocked(rear, ANGLES, params, 0.0, 300.0, 1.5)   # reversing, 1.5 to stop
    rear[:] = np.inf
    rear[0] = 1.0                                          # at 90 deg: beside, not behind
    assert rear_blocked(rear, ANGLES, params)
    assert not rear_blocked(rear[1:], ANGLES[1:] * 0.0 + 2.0, params)   # outside +-90


def _wall_on_the_left(gap: float) -> np.ndarray:
    """Return the ranges to a straight wall ``gap`` to the left, parallel to the heading."""
    with np.errstate(divide='ignore'):
        return np.where(ANGLES > 0.0, gap / np.sin(ANGLES), np.inf)


def test_with_other_way_a_robot_whose_goal_is_behind_turns_the_free_way_round():
    # A wall 60 px to the left; the goal 160 deg to the left, behind the robot.
    # Turning left by 30 deg heads into the wall within front_distance (rule 2),
    # the present heading is clear: the paper's robot holds its heading and
    # drives on away from its goal; with other_way it turns right, the way
    # round that is free.
    params = AvoidanceParams()
    scan = _wall_on_the_left(60.0)
    turn = math.radians(30.0)
    behind = math.radians(160.0)
    literal = avoid(scan, ANGLES, turn, params, 0.0, 300.0, goal_error=behind)
    assert (literal.turn, literal.rule) == (0.0, RULE_FRONT)
    other = replace(params, other_way=True)
    result = avoid(scan, ANGLES, turn, other, 0.0, 300.0, goal_error=behind)
    assert result.turn == pytest.approx(-turn) and not result.halt
    # A goal less than 90 deg off: held as before.
    assert avoid(scan, ANGLES, turn, other, 0.0, 300.0, goal_error=math.radians(60.0)).turn == 0.0
    # The other way blocked too (a wall on the right as well): held as before.
    both = np.minimum(scan, scan[::-1])
    assert avoid(both, ANGLES, turn, other, 0.0, 300.0, goal_error=behind).turn == 0.0
    # Without the goal's error the option cannot tell: held.
    assert avoid(scan, ANGLES, turn, other, 0.0, 300.0).turn == 0.0


def test_with_turn_guard_a_robot_beside_what_it_touches_does_not_turn_into_it():
    # A wall 100 px ahead (rule 2: turn to the nearest free sector, on the left)
    # and something 5.3 px away at 85 deg to the left, outside rule 1's reach
    # there (5 px plus 1.2 px to stop, times cos 85 deg).  The paper's robot
    # turns 30 deg left, which brings that within rule 1's reach at 55 deg;
    # with turn_guard it holds its heading instead.
    params = AvoidanceParams()
    with np.errstate(divide='ignore'):
        scan = np.abs(100.0 / np.cos(ANGLES))
    scan[np.argmin(np.abs(ANGLES - math.radians(85.0)))] = 5.3
    turn = math.radians(30.0)
    literal = avoid(scan, ANGLES, 0.0, params, 0.0, 300.0, 1.2)
    assert (literal.turn, literal.rule) == (pytest.approx(turn), RULE_FRONT)
    guard = replace(params, turn_guard=True)
    guarded = avoid(scan, ANGLES, 0.0, guard, 0.0, 300.0, 1.2)
    assert (guarded.turn, guarded.halt, guarded.rule) == (0.0, False, RULE_FRONT)
    # A turn away from it is made.
    away = avoid(np.where(scan == 5.3, 5.3, np.inf), ANGLES, -turn, guard, 0.0, 300.0, 1.2)
    assert away.turn == pytest.approx(-turn)
    # Rule 1 itself is unchanged.
    ahead = np.where(np.abs(ANGLES) < 0.01, 4.0, np.inf)
    assert avoid(ahead, ANGLES, turn, guard).rule == RULE_HALT


def test_with_commit_turn_rule_1_turns_on_the_way_it_began():
    params = AvoidanceParams(halt_distance=5.5)
    commit = replace(params, commit_turn=True)
    scan = np.full(181, np.inf)
    scan[90 + 60], scan[90 - 70] = 5.2, 5.4        # nearest on the left, another on the right
    max_turn = params.max_turn
    for side in (-1, 0, 1):                         # the paper's rule turns from the nearest
        assert avoid(scan, ANGLES, 0.0, params, halt_side=side).turn == -max_turn
    assert avoid(scan, ANGLES, 0.0, commit, halt_side=0).turn == -max_turn
    left = avoid(scan, ANGLES, 0.0, commit, halt_side=1)
    assert (left.turn, left.halt, left.rule) == (max_turn, True, RULE_HALT)
    assert avoid(scan, ANGLES, 0.0, commit, halt_side=-1).turn == -max_turn
    # No more than it takes to put what it reaches behind, plus min_turn.
    behind = np.where(np.arange(181) == 10, 5.2, np.inf)          # at -80 deg
    assert avoid(behind, ANGLES, 0.0, commit, halt_side=1).turn == \
        pytest.approx(math.radians(11.0))


def test_while_committed_no_turn_back_is_made():
    # A wall 100 px ahead: rule 2 turns the robot 30 deg left (the nearest free
    # sector), and nothing is within rule 1's reach.  Committed to the right
    # (rule 1 turned it right from something still near), it holds its heading
    # instead; committed to the left it turns; the goal's turn is held the same way.
    params = AvoidanceParams(commit_turn=True)
    with np.errstate(divide='ignore'):
        wall = np.abs(100.0 / np.cos(ANGLES))
    turn = math.radians(30.0)
    assert avoid(wall, ANGLES, 0.0, params, halt_side=0).turn == pytest.approx(turn)
    assert avoid(wall, ANGLES, 0.0, params, halt_side=1).turn == pytest.approx(turn)
    held = avoid(wall, ANGLES, 0.0, params, halt_side=-1)
    assert (held.turn, held.halt, held.rule) == (0.0, False, RULE_FRONT)
    assert avoid(wall, ANGLES, 0.0, replace(params, commit_turn=False),
                 halt_side=-1).turn == pytest.approx(turn)
    clear = np.full(181, np.inf)
    assert avoid(clear, ANGLES, 0.2, params, halt_side=-1).turn == 0.0
    assert avoid(clear, ANGLES, -0.2, params, halt_side=-1).turn == pytest.approx(-0.2)


def test_the_commitment_is_set_by_rule_1_and_lasts_its_steps():
    halted_right = AvoidanceResult(-0.5, True, RULE_HALT)
    halted_left = AvoidanceResult(0.5, True, RULE_HALT)
    steered = AvoidanceResult(0.1, False, RULE_FRONT)
    assert halt_side_after(halted_right, 0, 0, 4) == (-1, 4)
    assert halt_side_after(halted_left, -1, 2, 4) == (1, 4)       # rule 1's own way again
    side, left, ways = -1, 4, []
    for _ in range(5):                                           # steps without rule 1
        side, left = halt_side_after(steered, side, left, 4)
        ways.append(side)
    assert ways == [-1, -1, -1, 0, 0]
    assert halt_side_after(None, -1, 2, 4) == (-1, 1)           # the rules did not run
    assert halt_side_after(None, 0, 0, 4) == (0, 0)


def test_the_agent_commits_for_the_steps_it_takes_to_brake_from_full_speed():
    agent = _agent(commit_turn=True)
    limits = agent.params.limits
    assert agent._commit_steps == math.ceil(limits.v_max / (limits.decel * agent.params.period))
    assert agent._commit_steps == 4                               # 2 px/step, 0.5 px/step^2


def _turn_between_two_discs(params, second_deg, steps=24):
    # A robot at rest 0.3 px from two discs, one north of it and one at
    # ``second_deg``, as a robot wedged between an obstacle and another robot;
    # it only turns in place.  Rule 1 reaches each disc on about 20 deg of beams.
    second = math.radians(second_deg)
    centres = [(0.0, 10.3), (10.3 * math.cos(second), 10.3 * math.sin(second))]
    phi, side, left, headings, rules = math.pi, 0, 0, [], []
    for _ in range(steps):
        scan = ranges_to_discs(ANGLES, phi, (0.0, 0.0), centres, 5.0)
        result = avoid(scan, ANGLES, 0.0, params, halt_side=side)
        side, left = halt_side_after(result, side, left, 4)
        phi = math.remainder(phi + result.turn, 2.0 * math.pi)
        headings.append(math.degrees(phi))
        rules.append(result.rule)
    return headings, rules


def test_with_commit_turn_a_robot_between_two_contacts_turns_out_where_the_paper_dithers():
    # The second disc at 240 deg: 150 deg apart via the west, 210 via the east,
    # where there is a way out.
    paper = AvoidanceParams(halt_distance=5.5)
    headings, rules = _turn_between_two_discs(paper, 240.0)
    assert set(rules) == {RULE_HALT}                        # back and forth, for good
    assert len({round(h, 6) for h in headings}) == 2
    headings, rules = _turn_between_two_discs(replace(paper, commit_turn=True), 240.0)
    free = [rule != RULE_HALT for rule in rules].index(True)
    assert free <= 12                   # no halt: from here it drives away
    # Where it is free both discs are behind it.
    for centre in (90.0, 240.0):
        assert abs(math.remainder(math.radians(centre - headings[free - 1]),
                                  2.0 * math.pi)) > math.pi / 2


def test_commit_turn_cannot_free_a_robot_with_no_way_out_but_turns_on():
    # The second disc at 252 deg: no heading puts both out of rule 1's reach.
    # The paper's robot turns back and forth; the committed one turns round,
    # neither drives into a disc (rule 1 halts every step).
    paper = AvoidanceParams(halt_distance=5.5)
    for params in (paper, replace(paper, commit_turn=True)):
        _, rules = _turn_between_two_discs(params, 252.0)
        assert set(rules) == {RULE_HALT}


def test_the_agent_keeps_its_rule_1_turn_with_commit_turn():
    for commit, second in ((False, 1.0), (True, -1.0)):
        agent = _seeking_agent(commit_turn=commit, margin=0.1)
        state = UnicycleState(200.0, 200.0, 0.0, 0.0)
        first = np.full(181, np.inf)
        first[90 + 60], first[90 - 70] = 5.2, 5.4        # nearest on the left: turns right
        assert agent.step(10.0, state, (first, ANGLES)).omega < 0.0
        then = first[::-1].copy()                         # now nearest on the right
        assert math.copysign(1.0, agent.step(10.2, state, (then, ANGLES)).omega) == second


def test_with_goal_bound_rules_2_to_4_do_not_look_beyond_the_goal():
    # An obstacle 40 px straight ahead: rule 2 turns the paper's robot toward a
    # free sector.  With the goal 31 px away (nearer than the obstacle) the
    # obstacle cannot be on the way there, and the goal's turn stands.
    params = AvoidanceParams()
    scan = np.where(np.abs(ANGLES) < math.radians(10.0), 40.0, np.inf)
    turn = math.radians(-6.0)
    literal = avoid(scan, ANGLES, turn, params, 0.0, 300.0, goal_distance=31.0)
    assert literal.rule == RULE_FRONT
    bound = replace(params, goal_bound=True)
    result = avoid(scan, ANGLES, turn, bound, 0.0, 300.0, goal_distance=31.0)
    assert (result.turn, result.halt, result.rule) == (pytest.approx(turn), False, RULE_NONE)
    # The goal beyond the obstacle: the obstacle is on the way, and rule 2 fires.
    assert avoid(scan, ANGLES, turn, bound, 0.0, 300.0, goal_distance=41.0) == literal
    # No goal (inf or not given): every reading counts.
    assert avoid(scan, ANGLES, turn, bound, 0.0, 300.0, goal_distance=math.inf) == literal
    assert avoid(scan, ANGLES, turn, bound, 0.0, 300.0) == literal
    # Rule 1 sees every reading, beyond the goal too.
    close = np.where(np.abs(ANGLES) < 0.01, 4.0, np.inf)
    assert avoid(close, ANGLES, turn, bound, 0.0, 300.0, goal_distance=1.0).rule == RULE_HALT


def test_the_agent_bounds_its_rules_by_the_distance_to_its_goal():
    # The goal 100 px east (the neighbours' mean); an obstacle 120 px ahead, beyond it.
    scan = (np.where(np.abs(ANGLES) < math.radians(10.0), 120.0, np.inf), ANGLES)
    state = UnicycleState(200.0, 200.0, 0.0, 2.0)
    assert _seeking_agent().step(10.0, state, scan).rule == RULE_FRONT
    cmd = _seeking_agent(goal_bound=True).step(10.0, state, scan)
    assert cmd.rule == RULE_NONE and cmd.r == pytest.approx(100.0, abs=1.0)


@pytest.mark.slow
def test_with_goal_bound_the_last_robot_joins_a_group_gathered_beside_an_obstacle():
    # The study's arena of seed 90 at 5 %: five robots halt between an obstacle
    # and a zone's corner; the sixth, 31-36 px from its goal, is turned away by
    # the obstacle behind the point (rule 2 reaches 150 px) and circles for
    # the whole run.  Rules bounded by its goal let it in.
    from consensus_agent.scenario_loader import scenario_from_dict as from_dict
    from consensus_sim.batch import simulate
    from consensus_sim.contacts import SAFE_OPTIONS
    from consensus_sim.study_runs import resolve, Task
    from consensus_sim.sweep import Variant
    outcomes = {}
    for on in (False, True):
        sets = tuple((f, on if f == 'avoidance.goal_bound' else v) for f, v in SAFE_OPTIONS)
        run = resolve(Task(90, 0.05, 'history_backtrack', Variant(None, sets)))
        result = simulate(from_dict(run.scenario, run.scenario['name']), 'history_backtrack')
        outcomes[on] = result.outcome
    assert not outcomes[False].reached
    assert outcomes[True].reached and outcomes[True].collisions == 0
    assert outcomes[True].time_s < 100.0


@pytest.mark.parametrize('other_way', [False, True])
def test_the_agent_passes_its_whole_goal_error_to_other_way(other_way):
    agent = _seeking_agent(other_way=other_way)
    # Heading 170 deg, the goal at 0 deg: the near way round is to the right,
    # where a wall runs 60 px away.
    state = UnicycleState(200.0, 200.0, math.radians(170.0), 2.0)
    cmd = agent.step(10.0, state, (_wall_on_the_left(60.0)[::-1], ANGLES))
    assert cmd.heard == (2, 4, 6) and cmd.v > 0.0
    if other_way:
        assert cmd.omega > 0.0                   # turns left, the free way round
    else:
        assert cmd.omega == 0.0                  # holds its heading, away from the goal


def _seeking_agent(**avoidance):
    # Seeking, every neighbour heard, all of them east of the robot at (300, 200).
    agent = _agent(**avoidance)
    agent.mode, agent.step_count = agent.mode.SEEK, 50
    for k in range(11):
        for peer in (2, 4, 6):
            agent.receive(peer, 9.0 + 0.1 * k, 300.0, 200.0)
    return agent


def _agent(**avoidance):
    scenario = scenario_with('open_arena', tuple((f'avoidance.{k}', v)
                                                 for k, v in avoidance.items()))
    return Agent(1, (2, 4, 6), 'backtracking', AgentParams.from_scenario(scenario, 0))


def test_a_reversing_robot_brakes_when_its_back_is_not_clear():
    agent = _agent()
    agent.mode, agent.step_count = agent.mode.BACKTRACK, 50       # reversing, cut off
    state = UnicycleState(200.0, 200.0, 0.0, -1.0)
    clear = (np.full(181, np.inf), ANGLES)
    # 5.2 straight behind: within 5 px plus the 0.24 px it needs to stop.
    blocked = (np.where(np.arange(181) == 90, 5.2, np.inf), ANGLES)
    assert agent.step(10.0, state, None, clear).v < -1.0       # goes on reversing
    agent.mode = agent.mode.BACKTRACK
    cmd = agent.step(10.2, state, None, blocked)
    assert -1.0 < cmd.v <= 0.0 and agent.counters.rear_halts == 1


def test_neighbours_heard_are_seen_where_their_broadcasts_say_they_will_be():
    agent = _agent(neighbours=True)
    params = agent.params
    # Robot 2 is heard 40 px ahead, coming straight at us at 10 px/s.
    for k, x in enumerate((140.0, 138.0, 136.0, 134.0)):
        for j in (2, 4, 6):
            agent.receive(j, 0.2 * k, x if j == 2 else 500.0 + j, 100.0 if j == 2 else 600.0)
    state = UnicycleState(100.0, 100.0, 0.0, 2.0)
    heard = agent.heard(0.6 + max(params.link_delays.values()))
    assert heard
    empty = (np.full(181, np.inf), ANGLES)
    seen, rear = agent._with_neighbours(0.6 + max(params.link_delays.values()), state, heard,
                                        empty, None)
    ahead = seen[0][90]
    assert ahead < 40.0 - params.robot_radius                   # nearer than it is now
    assert np.isinf(rear[0]).all()                              # nobody behind
    # Without the option the scan is left alone.
    assert not _agent().params.avoidance.neighbours


def test_a_robot_without_a_laser_avoids_the_neighbours_it_hears():
    agent = _agent(neighbours=True)
    t = 0.0
    for k, x in enumerate((112.0, 112.0, 112.0, 112.0)):      # robot 2 at rest 12 px ahead
        t = 0.2 * k
        for j in (2, 4, 6):
            agent.receive(j, t, x if j == 2 else 500.0 + j, 100.0 if j == 2 else 600.0)
    now = t + max(agent.params.link_delays.values())
    state = UnicycleState(100.0, 100.0, 0.0, 2.0)
    seen, rear = agent._with_neighbours(now, state, agent.heard(now), None, None)
    assert len(seen[1]) == 181 and seen[0][90] == pytest.approx(12.0 - agent.params.robot_radius)
    assert np.isinf(rear[0]).all()
    # Seeking with no scan at all, the robot steers by the rules around it.
    agent.mode, agent.step_count = agent.mode.SEEK, 50
    assert agent.step(now, state, None).rule != RULE_NONE
    # Without the option a robot without a laser drives on blind, as the paper's did.
    blind = _agent()
    for k in range(4):
        for j in (2, 4, 6):
            blind.receive(j, 0.2 * k, 112.0 if j == 2 else 500.0 + j,
                          100.0 if j == 2 else 600.0)
    blind.mode, blind.step_count = blind.mode.SEEK, 50
    assert blind.step(now, state, None).rule == RULE_NONE


def test_ranges_to_discs():
    r = ranges_to_discs(np.array([0.0, math.pi / 2, math.pi]), 0.0, (0.0, 0.0),
                        [(10.0, 0.0)], 2.0)
    assert r[0] == pytest.approx(8.0) and np.isinf(r[1:]).all()
    assert ranges_to_discs(np.array([0.3]), 0.0, (0.0, 0.0), [(0.5, 0.0)], 2.0)[0] == 0.0
    assert np.isinf(ranges_to_discs(np.array([0.0]), 0.0, (0, 0), np.zeros((0, 2)), 1.0))


def test_a_scan_from_an_offset_mount_is_seen_from_the_centre():
    mount = (3.0, 1.0, 0.0)
    assert has_offset(mount) and not has_offset((0.0, 0.0, 0.0))
    origins, heading = laser_origins(np.array([[10.0, 20.0, math.pi / 2]]), mount)
    np.testing.assert_allclose(origins, [[9.0, 23.0]])
    np.testing.assert_allclose(heading, [math.pi / 2])
    ranges, bearings = centre_scan(np.array([4.0, np.inf, -1.0]),
                                   np.array([0.0, 0.5, -0.5]), mount)
    assert ranges[0] == pytest.approx(math.hypot(7.0, 1.0))
    assert bearings[0] == pytest.approx(math.atan2(1.0, 7.0))
    assert np.isinf(ranges[1]) and ranges[2] == -1.0            # no returns stay so


def test_the_simulated_laser_is_cast_from_its_mount():
    centred = scenario_with('open_arena')
    mounted = scenario_with('open_arena', (('laser.mount', [3.0, 0.0, 0.0]),))
    a, b = Bases(centred).scan(), Bases(mounted).scan()
    finite = np.isfinite(a[:, 90]) & np.isfinite(b[:, 90])
    np.testing.assert_allclose(b[finite, 90], a[finite, 90] - 3.0)   # straight ahead
    back = Bases(mounted).scan(rear=True)
    assert back.shape == a.shape


def test_distances_from_the_body_edge_are_the_radius_more_from_the_centre():
    edge = scenario_with('open_arena', (('avoidance.reference', 'edge'),))
    centre = scenario_with('open_arena')
    r = edge.robot_radius
    assert edge.avoidance.halt_distance == centre.avoidance.halt_distance + r
    assert edge.avoidance.front_distance == centre.avoidance.front_distance + r
    assert edge.avoidance.corridor_half_width == centre.avoidance.corridor_half_width + r
    assert edge.avoidance.side_distance == centre.avoidance.side_distance + r
    assert edge.avoidance.reference == 'edge'


@pytest.mark.parametrize('field,value,words', [
    ('avoidance', {'reference': 'body'}, 'avoidance.reference'),
    ('avoidance', {'clearance': -1}, 'avoidance.clearance'),
    ('avoidance', {'neighbours': 'yes'}, 'avoidance.neighbours'),
    ('avoidance', {'other_way': 'yes'}, 'avoidance.other_way'),
    ('avoidance', {'margin': -0.1}, 'avoidance.margin'),
    ('avoidance', {'turn_guard': 0}, 'avoidance.turn_guard'),
    ('avoidance', {'commit_turn': 'on'}, 'avoidance.commit_turn'),
    ('avoidance', {'goal_bound': 'yes'}, 'avoidance.goal_bound'),
    ('laser', {'rear': 1}, 'laser.rear'),
    ('laser', {'mount': [1, 2]}, 'laser.mount'),
    ('laser', {'mount': [9, 0, 0]}, 'laser.mount'),          # outside a 5 px robot
    ('arena', {'contacts': 'soft'}, 'arena.contacts'),
])
def test_bad_option_values_name_the_field(field, value, words):
    data = merged_scenario_dict('open_arena')
    data[field] = {**data.get(field, {}), **value}
    with pytest.raises(ScenarioError, match=words.replace('.', r'\.')):
        scenario_from_dict(data, 'test.yaml')


def test_the_vectorised_path_refuses_commit_turn_by_name():
    from consensus_sim.vectorised import simulate_vectorised
    scenario = scenario_with('open_arena', (('avoidance.commit_turn', True),))
    with pytest.raises(ValueError, match='commit_turn'):
        simulate_vectorised(scenario, 'backtracking', steps=2)
