"""Tests of the laser-sector obstacle avoidance rules on hand-made scans."""

import math

from consensus_agent.avoidance import (
    avoid, AvoidanceResult, free_sector_offset, RULE_CORRIDOR, RULE_FRONT, RULE_HALT,
    RULE_NAMES, RULE_NONE, RULE_SIDE, valid_ranges)
from consensus_agent.scenario import AvoidanceParams
import numpy as np
import pytest

P = AvoidanceParams()
ANGLES = np.radians(np.linspace(-90, 90, 181))
MAX_TURN = math.radians(30.0)
FRONT_BEAMS = (-2, -1, 0, 1, 2)


def scan(readings=None, fill=math.inf):
    """Return 181 ranges over +-90 deg: ``fill`` except the beams {degrees: range}."""
    ranges = np.full(181, fill, dtype=float)
    for degrees, value in (readings or {}).items():
        ranges[int(degrees) + 90] = value
    return ranges


def run(readings=None, goal_turn=0.0, **kwargs):
    """Apply the rules with the paper's parameters to a hand-made scan."""
    return avoid(scan(readings), ANGLES, goal_turn, P, **kwargs)


def degrees(result):
    """Return the turn of a result in degrees."""
    return math.degrees(result.turn)


def corridor_turn(r, theta_deg):
    """Return the corridor rule's expected turn magnitude (deg) for a hit at (r, theta)."""
    needed = math.degrees(math.asin(min(1.0, 5.0 / r))) - abs(theta_deg) + 1.0
    return max(1.0, min(30.0, needed))


# --- the parameters and the empty cases ----------------------------------------

def test_defaults_are_the_paper_values():
    assert P.halt_distance == 5.0
    assert P.front_distance == 150.0
    assert P.front_half_angle == pytest.approx(math.radians(2.0))
    assert P.sector_width == pytest.approx(math.radians(4.0))
    assert P.corridor_half_width == 5.0
    assert (P.corridor_min_angle, P.corridor_max_angle) == pytest.approx(
        (math.radians(3.0), math.radians(60.0)))
    assert P.side_distance == 8.0
    assert (P.side_min_angle, P.side_max_angle) == pytest.approx(
        (math.radians(61.0), math.radians(90.0)))
    assert (P.min_turn, P.max_turn) == pytest.approx((math.radians(1.0), MAX_TURN))
    assert RULE_NAMES[RULE_HALT] == 'halt' and RULE_NAMES[RULE_SIDE] == 'side'


def test_free_scan_returns_the_goal_turn():
    result = run(goal_turn=0.3)
    assert result == AvoidanceResult(0.3, False, RULE_NONE)


def test_free_scan_limits_the_goal_turn():
    assert run(goal_turn=1.0).turn == pytest.approx(MAX_TURN)
    assert run(goal_turn=-1.0).turn == pytest.approx(-MAX_TURN)


@pytest.mark.parametrize('goal_turn', [0.0, 0.2, -0.4, 2.0])
def test_empty_scan_returns_the_goal_turn(goal_turn):
    result = avoid([], [], goal_turn, P)
    assert result.rule == RULE_NONE and not result.halt
    assert result.turn == pytest.approx(max(-MAX_TURN, min(MAX_TURN, goal_turn)))


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match='shape'):
        avoid(np.ones(181), np.zeros(180), 0.0, P)
    with pytest.raises(ValueError):
        avoid(np.ones((2, 3)), np.zeros(6), 0.0, P)


# --- rule 1: halt -------------------------------------------------------------------

@pytest.mark.parametrize('theta', [1, 10, 45, 61, 89, 90])
@pytest.mark.parametrize('sign', [1, -1])
def test_halt_anywhere_in_front_turns_away(theta, sign):
    result = run({sign * theta: 5.0})
    assert result.halt and result.rule == RULE_HALT
    assert result.turn == pytest.approx(-sign * MAX_TURN)


def test_halt_straight_ahead_turns_at_max_rate():
    result = run({0: 2.0})
    assert result.halt and result.rule == RULE_HALT
    assert abs(result.turn) == pytest.approx(MAX_TURN)


def test_just_beyond_halt_distance_does_not_halt():
    result = run({90: 5.01})
    assert not result.halt
    assert result.rule == RULE_SIDE


def test_halt_turns_away_from_the_nearest_contact():
    result = run({20: 3.0, -20: 4.0})
    assert result.halt and result.turn == pytest.approx(-MAX_TURN)
    result = run({20: 4.5, -35: 1.0})
    assert result.halt and result.turn == pytest.approx(MAX_TURN)


def test_halt_ignores_the_goal_turn():
    result = run({30: 4.0}, goal_turn=0.4)
    assert result.halt and result.turn == pytest.approx(-MAX_TURN)


@pytest.mark.parametrize('theta, reach', [(0, 15.0), (60, 10.0), (-60, 10.0), (90, 5.0)])
def test_speed_aware_halt_widens_by_cos(theta, reach):
    assert run({theta: reach - 0.05}, stopping_distance=10.0).halt
    assert not run({theta: reach + 0.05}, stopping_distance=10.0).halt


def test_speed_aware_halt_straight_ahead_only():
    # 14.9 px ahead halts a robot that needs 10 px to stop, not one at rest.
    assert run({0: 14.9}, stopping_distance=10.0).halt
    result = run({0: 14.9})
    assert not result.halt and result.rule == RULE_FRONT
    # At 90 deg the rule stays the paper's 5 px.
    assert not run({90: 6.0}, stopping_distance=100.0).halt


def test_negative_stopping_distance_does_not_narrow_the_halt():
    assert run({0: 5.0}, stopping_distance=-10.0).halt
    assert not run({0: 5.5}, stopping_distance=-10.0).halt


# --- rule 2: front --------------------------------------------------------------------

@pytest.mark.parametrize('theta', FRONT_BEAMS)
def test_front_reading_turns_to_nearest_free_sector_left_by_default(theta):
    result = run({theta: 100.0})
    assert result.rule == RULE_FRONT and not result.halt
    expected = -4.0 if theta == 2 else 4.0   # a reading at +2 deg also blocks the +4 sector
    assert degrees(result) == pytest.approx(expected)


def test_front_rule_distance_boundary():
    assert run({0: 150.0}).rule == RULE_FRONT
    assert run({0: 150.5}).rule == RULE_NONE


def test_front_rule_angle_boundary():
    # 3 deg is outside the +-2 deg front cone and, at 100 px, outside the corridor.
    assert run({3: 100.0}).rule == RULE_NONE
    assert run({-3: 100.0}).rule == RULE_NONE


def test_front_picks_the_other_side_when_one_side_is_blocked():
    left = dict.fromkeys(range(0, 31), 100.0)
    assert degrees(run(left)) == pytest.approx(-4.0)
    right = dict.fromkeys(range(-30, 1), 100.0)
    assert degrees(run(right)) == pytest.approx(4.0)


def test_front_goes_farther_when_the_near_sectors_are_blocked():
    blocked = dict.fromkeys(range(-9, 10), 100.0)
    result = run(blocked)
    # Sectors +-4 and +-8 hold readings (beams up to +-9); +12 is free.
    assert result.rule == RULE_FRONT
    assert degrees(result) == pytest.approx(12.0)


@pytest.mark.parametrize('sign', [1, -1])
def test_front_tie_break_goes_to_the_goal_side(sign):
    goal = sign * math.radians(10.0)
    # Blocked straight ahead and along the goal heading: both frames fire rule 2.
    result = run({0: 100.0, sign * 10: 100.0}, goal_turn=goal)
    assert result.rule == RULE_FRONT
    assert degrees(result) == pytest.approx(sign * 4.0)


def test_reading_at_front_distance_blocks_a_sector():
    assert degrees(run({0: 100.0, 4: 150.0})) == pytest.approx(-4.0)
    assert degrees(run({0: 100.0, 4: 150.5})) == pytest.approx(4.0)


def test_free_sector_tie_break_follows_prefer():
    r = scan({0: 100.0})
    view = (float(ANGLES[0]), float(ANGLES[-1]))
    assert math.degrees(free_sector_offset(r, ANGLES, view, 0.0, P)) == pytest.approx(4.0)
    assert math.degrees(free_sector_offset(r, ANGLES, view, 0.1, P)) == pytest.approx(4.0)
    assert math.degrees(free_sector_offset(r, ANGLES, view, -0.1, P)) == pytest.approx(-4.0)


def test_no_free_sector_picks_the_farthest_nearest_reading():
    readings = dict.fromkeys(range(-22, -17), 140.0)   # the -20 deg sector, 20 +- 2 deg
    ranges = scan(readings, fill=100.0)
    result = avoid(ranges, ANGLES, 0.0, P)
    assert result.rule == RULE_FRONT
    assert degrees(result) == pytest.approx(-20.0)


def test_no_free_sector_offset_may_exceed_the_turn_limit():
    readings = dict.fromkeys(range(58, 63), 140.0)      # the +60 deg sector
    ranges = scan(readings, fill=100.0)
    view = (float(ANGLES[0]), float(ANGLES[-1]))
    offset = free_sector_offset(ranges, ANGLES, view, 0.0, P)
    assert math.degrees(offset) == pytest.approx(60.0)
    assert avoid(ranges, ANGLES, 0.0, P).turn == pytest.approx(MAX_TURN)


def test_free_sector_offset_with_empty_view_is_zero():
    r = scan({0: 100.0})
    assert free_sector_offset(r, ANGLES, (-0.01, 0.01), 0.0, P) == 0.0


@pytest.mark.parametrize('prefer', [0.0, -0.1])
@pytest.mark.parametrize('beam', [b for b in range(-45, 46) if abs(b) > 2])
def test_chosen_sector_leaves_the_front_cone_clear(beam, prefer):
    """After turning to the chosen free sector, rule 2 no longer sees a reading."""
    r = scan({0: 100.0, beam: 100.0})
    view = (float(ANGLES[0]), float(ANGLES[-1]))
    offset = math.degrees(free_sector_offset(r, ANGLES, view, prefer, P))
    # No reading within 150 px lies within +-2 deg (rule 2's closed cone) of the new heading.
    for obstacle in (0, beam):
        assert abs(obstacle - offset) > 2.0 + 1e-6, (obstacle, offset)
    assert abs(offset) in (pytest.approx(4.0), pytest.approx(8.0))


def test_reading_on_a_sector_edge_blocks_the_sector():
    # 6 deg is 2 deg from the +4 sector's centre: turning there would meet it in the front cone.
    result = run({0: 100.0, 6: 100.0})
    assert result.rule == RULE_FRONT
    assert degrees(result) == pytest.approx(-4.0)
    # Mirrored, with the goal to the right so that the right is preferred.
    result = run({0: 100.0, -10: 100.0, -6: 100.0}, goal_turn=math.radians(-10.0))
    assert result.rule == RULE_FRONT
    assert degrees(result) == pytest.approx(4.0)


# --- rule 3: corridor -----------------------------------------------------------------

@pytest.mark.parametrize('theta, r', [(10, 20.0), (-30, 9.0), (40, 7.7), (3, 90.0), (60, 5.7),
                                      (-60, 5.7), (-3, 95.0), (25, 11.0)])
def test_corridor_turns_away_by_the_least_clearing_angle(theta, r):
    assert r * math.sin(math.radians(abs(theta))) < 5.0
    result = run({theta: r})
    assert result.rule == RULE_CORRIDOR and not result.halt
    expected = -math.copysign(corridor_turn(r, theta), theta)
    assert degrees(result) == pytest.approx(expected)


def test_corridor_turn_values():
    assert degrees(run({10: 20.0})) == pytest.approx(-(math.degrees(math.asin(0.25)) - 9.0))
    assert degrees(run({-30: 9.0})) == pytest.approx(math.degrees(math.asin(5.0 / 9.0)) - 29.0)


def test_corridor_turn_is_clipped_to_max_turn():
    result = run({3: 5.5})
    assert not result.halt and result.rule == RULE_CORRIDOR
    assert result.turn == pytest.approx(-MAX_TURN)


def test_corridor_turn_is_at_least_min_turn():
    result = run({40: 7.7})
    assert abs(degrees(result)) >= 1.0
    assert abs(degrees(result)) < 2.0


@pytest.mark.parametrize('readings', [
    {61: 9.0},        # beyond the corridor's 60 deg, beyond the side distance
    {45: 7.2},        # 7.2 sin 45 = 5.09: outside the corridor
    {20: 15.0},       # 15 sin 20 = 5.13
    {-50: 6.6},       # 6.6 sin 50 = 5.06
    {1: math.inf},
])
def test_reading_outside_the_corridor_does_nothing(readings):
    result = run(readings)
    assert result == AvoidanceResult(0.0, False, RULE_NONE)


@pytest.mark.parametrize('sign', [1, -1])
def test_corridor_nearest_hit_decides(sign):
    result = run({-sign * 10: 20.0, sign * 20: 12.0})
    assert result.rule == RULE_CORRIDOR
    assert degrees(result) == pytest.approx(-sign * corridor_turn(12.0, 20))


def test_corridor_starts_at_three_degrees():
    angles = np.radians([-90.0, -2.5, 2.5, 90.0])
    # 100 sin 2.5 deg = 4.4 px: inside the width, but closer to the heading than 3 deg.
    result = avoid([math.inf, 200.0, 100.0, math.inf], angles, 0.0, P)
    assert result == AvoidanceResult(0.0, False, RULE_NONE)
    result = avoid([math.inf, math.inf, 90.0, math.inf], np.radians([-90.0, 0.0, 3.0, 90.0]),
                   0.0, P)
    assert result.rule == RULE_CORRIDOR


# --- rule 4: side -----------------------------------------------------------------------

@pytest.mark.parametrize('theta', [61, 70, 90])
@pytest.mark.parametrize('sign', [1, -1])
def test_side_turns_thirty_degrees_away(theta, sign):
    result = run({sign * theta: 8.0})
    assert result.rule == RULE_SIDE and not result.halt
    assert result.turn == pytest.approx(-sign * MAX_TURN)


def test_side_boundaries():
    assert run({70: 8.1}).rule == RULE_NONE
    assert run({60: 8.0}).rule == RULE_NONE     # 8 sin 60 = 6.9: not in the corridor either


def test_side_nearest_reading_decides():
    result = run({65: 7.0, -80: 6.0})
    assert result.rule == RULE_SIDE and result.turn == pytest.approx(MAX_TURN)


# --- priority -----------------------------------------------------------------------------

def test_halt_beats_the_other_rules():
    result = run({80: 4.0, 0: 100.0, 10: 20.0, -70: 7.0})
    assert result.halt and result.rule == RULE_HALT
    assert result.turn == pytest.approx(-MAX_TURN)


def test_front_beats_corridor_and_side():
    result = run({0: 100.0, 10: 20.0, -70: 7.0})
    assert result.rule == RULE_FRONT and not result.halt
    assert degrees(result) == pytest.approx(4.0)


def test_corridor_beats_side():
    result = run({10: 20.0, -70: 7.0})
    assert result.rule == RULE_CORRIDOR
    assert degrees(result) == pytest.approx(-corridor_turn(20.0, 10))


# --- invalid readings -----------------------------------------------------------------------

@pytest.mark.parametrize('value', [math.nan, -1.0, -0.0001, -math.inf, math.inf])
def test_invalid_readings_are_ignored(value):
    result = run({0: value, 45: value, -80: value})
    assert result == AvoidanceResult(0.0, False, RULE_NONE)


def test_readings_below_range_min_are_ignored():
    assert run({0: 4.0}, range_min=10.0).rule == RULE_NONE
    assert run({0: 10.0}, range_min=10.0).rule == RULE_FRONT


def test_readings_above_range_max_are_ignored():
    assert run({0: 120.0}, range_max=100.0).rule == RULE_NONE
    assert run({0: 100.0}, range_max=100.0).rule == RULE_FRONT


def test_valid_ranges_replaces_invalid_with_inf():
    r = valid_ranges([1.0, math.nan, -2.0, 0.5, 400.0, 3.0, math.inf], 1.0, 300.0)
    assert np.array_equal(r, [1.0, np.inf, np.inf, np.inf, np.inf, 3.0, np.inf])
    # A negative range_min does not make negative readings valid.
    assert np.isinf(valid_ranges([-1.0], -5.0, 10.0)).all()


# --- the two-frame scheme -------------------------------------------------------------------

@pytest.mark.parametrize('sign', [1, -1])
def test_blocked_goal_heading_with_clear_present_heading_holds(sign):
    goal = sign * math.radians(20.0)
    result = run({sign * 20: 100.0}, goal_turn=goal)
    assert result == AvoidanceResult(0.0, False, RULE_FRONT)


def test_goal_heading_into_corridor_hit_holds_and_reports_corridor():
    # At 25 deg and 50 px: 4.4 px off the intended heading (20 deg), 21 px off the present one.
    result = run({25: 50.0}, goal_turn=math.radians(20.0))
    assert result == AvoidanceResult(0.0, False, RULE_CORRIDOR)


def test_both_headings_blocked_uses_the_present_frame_rule():
    goal = math.radians(20.0)
    # The intended heading meets the reading at 20 deg (rule 2); the present
    # heading has a corridor hit at -10 deg, 20 px.
    result = run({20: 100.0, -10: 20.0}, goal_turn=goal)
    assert result.rule == RULE_CORRIDOR and not result.halt
    assert degrees(result) == pytest.approx(corridor_turn(20.0, -10))


def test_both_headings_front_blocked_turns_to_a_present_frame_sector():
    result = run({20: 100.0, 0: 100.0}, goal_turn=math.radians(20.0))
    assert result.rule == RULE_FRONT
    assert degrees(result) == pytest.approx(4.0)


def test_goal_turn_clear_of_an_obstacle_off_the_present_heading():
    # Straight ahead is blocked but the goal heading (-20 deg) is clear: the goal turn stands.
    result = run({0: 100.0}, goal_turn=math.radians(-20.0))
    assert result == AvoidanceResult(math.radians(-20.0), False, RULE_NONE)


def test_zero_goal_turn_uses_the_rule_turn():
    result = run({30: 9.0}, goal_turn=0.0)
    assert result.rule == RULE_CORRIDOR
    assert degrees(result) == pytest.approx(-corridor_turn(9.0, 30))


# --- the result is always within the turn limit -------------------------------------------

def test_turn_always_within_max_turn_on_random_scans():
    rng = np.random.default_rng(7)
    for _ in range(300):
        ranges = rng.choice([math.inf, math.nan, -1.0, 3.0, 7.0, 20.0, 100.0, 200.0],
                            size=181, p=[0.5, 0.05, 0.05, 0.02, 0.08, 0.1, 0.1, 0.1])
        goal = rng.uniform(-2.0, 2.0)
        result = avoid(ranges, ANGLES, goal, P, stopping_distance=rng.uniform(0.0, 20.0))
        assert math.isfinite(result.turn)
        assert abs(result.turn) <= MAX_TURN + 1e-12
        assert result.rule in (RULE_NONE, RULE_HALT, RULE_FRONT, RULE_CORRIDOR, RULE_SIDE)
        assert result.halt == (result.rule == RULE_HALT)
