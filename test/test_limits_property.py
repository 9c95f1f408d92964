"""
Property tests: every command of the core stays within the motion limits.

Random states, laser scans (with NaN, inf and negative readings), neighbour
sets, broadcasts, behaviours and step sequences go through ``Agent.step``;
every command must be finite, within [v_min, v_max] and +-omega_max, and
change the speed by no more than the core's own acceleration limits allow
(+a when speeding up, d when braking).

Hypothesis draws the agent, the parameters and one seed per step; the seed
drives a numpy generator for that step's state, scan and broadcasts, which
keeps the generation cheap enough for thousands of examples.
"""

from dataclasses import replace
import math

from consensus_agent.avoidance import avoid, RULE_NAMES
from consensus_agent.behaviours import Agent, AgentParams, BEHAVIOURS, Mode
from consensus_agent.model import step as model_step, UnicycleState
from consensus_agent.scenario import AvoidanceParams, MotionLimits
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np

T = 0.2
LIMITS = MotionLimits(v_max=10.0, v_min=-10.0, accel=2.5, decel=12.5,
                      omega_max=math.radians(30.0) / T)
BASE = AgentParams(
    period=T, limits=LIMITS, ccr=30.0, step_min=10, b1=5, b2=10, phi_b=math.radians(45.0),
    backtrack_max_steps=20, processing_delay=0.1, link_delays={2: 0.6, 3: 0.0},
    peer_gain=0.1, peer_timeout=0.3)
PEERS = (2, 3, 4, 5, 6)
SETTINGS = settings(max_examples=600, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
READINGS = (math.nan, math.inf, -math.inf, -1.0, 0.0, 3.0, 5.0, 8.0, 150.0, 1e6)
FILLS = (math.inf, math.nan, 300.0, 160.0, 30.0, -1.0)
SEEDS = st.integers(0, 2 ** 32 - 1)


def random_state(rng, limits):
    """Return a state within ``limits``, often at a limit or at rest."""
    def pick(low, high):
        kind = rng.integers(0, 5)
        return (low, high, 0.0)[kind] if kind < 3 else float(rng.uniform(low, high))
    return UnicycleState(float(rng.uniform(-2000.0, 2000.0)), float(rng.uniform(-2000.0, 2000.0)),
                         float(rng.uniform(-math.pi, math.pi)),
                         pick(limits.v_min, limits.v_max),
                         pick(-limits.omega_max, limits.omega_max))


def random_scan(rng):
    """Return None or a (ranges, angles) scan over +-90 deg with invalid readings."""
    if rng.integers(0, 5) == 0:
        return None
    n = int(rng.choice([0, 1, 2, 19, 181, 181, 181]))
    ranges = np.full(n, FILLS[rng.integers(0, len(FILLS))])
    if n:
        k = int(rng.integers(0, 30))
        index = rng.integers(0, n, k)
        values = np.where(rng.random(k) < 0.4, rng.choice(READINGS, k),
                          rng.uniform(-20.0, 400.0, k))
        ranges[index] = values
    return ranges, np.radians(np.linspace(-90.0, 90.0, n))


def broadcast(rng, agent, t, state):
    """Feed random broadcasts (some late, some from strangers) near or far from ``state``."""
    for j in PEERS:
        if rng.random() < 0.4:
            continue
        lag = float(rng.choice([0.0, 0.0, 0.0, 0.2, 0.6, 1.0]))
        spread = float(rng.choice([5.0, 40.0, 300.0, 3000.0]))
        x, y = state.x + rng.uniform(-spread, spread), state.y + rng.uniform(-spread, spread)
        assert agent.receive(j, t - lag, x, y) == (j in agent.neighbours)


@st.composite
def agents(draw, params=BASE):
    """Draw an agent: behaviour, neighbour set, link delays and turn side."""
    neighbours = tuple(draw(st.lists(st.sampled_from(PEERS), unique=True, max_size=4)))
    delays = {j: draw(st.sampled_from([0.0, 0.1, 0.3, 0.6]) | st.floats(0.0, 0.6))
              for j in neighbours}
    params = replace(params, link_delays=delays,
                     turn_side=draw(st.sampled_from(['left', 'right', 'laser'])),
                     peer_gain=draw(st.sampled_from([0.1, 0.5, 3.0])))
    return Agent(1, neighbours, draw(st.sampled_from(BEHAVIOURS)), params)


def check(cmd, state, agent):
    """Assert that one command of ``agent`` respects the limits from ``state``."""
    params = agent.params
    lim = params.limits
    assert math.isfinite(cmd.v) and math.isfinite(cmd.omega), cmd
    assert lim.v_min <= cmd.v <= lim.v_max, cmd
    assert abs(cmd.omega) <= lim.omega_max, (cmd.omega, lim.omega_max)
    dv = abs(cmd.v - state.v)
    assert dv <= max(lim.accel, lim.decel) * params.period + 1e-9, (state.v, cmd)
    if abs(cmd.v) > abs(state.v):
        assert dv <= lim.accel * params.period + 1e-9, (state.v, cmd)   # speeding up: +a
    assert isinstance(cmd.mode, Mode) and cmd.mode == agent.mode
    assert set(cmd.heard) <= set(agent.neighbours)
    assert cmd.goal is None or all(math.isfinite(c) for c in cmd.goal)
    assert 0 <= cmd.rule < len(RULE_NAMES)


@SETTINGS
@given(agent=agents(), seeds=st.lists(SEEDS, min_size=20, max_size=70))
def test_commands_within_limits_from_random_states(agent, seeds):
    """Any state at any step (half of them jumps): the command stays within the limits."""
    state = None
    for k, seed in enumerate(seeds, start=1):
        rng = np.random.default_rng(seed)
        t = k * T
        if state is None or rng.random() < 0.5:
            state = random_state(rng, LIMITS)
        broadcast(rng, agent, t, state)
        cmd = agent.step(t, state, random_scan(rng))
        check(cmd, state, agent)
        state = model_step(state, cmd.v, cmd.omega, T)


@SETTINGS
@given(agent=agents(), start=SEEDS, seeds=st.lists(SEEDS, min_size=20, max_size=80))
def test_commands_within_limits_closed_loop(agent, start, seeds):
    """Commands integrated with the model: the agent's own trajectory stays within limits."""
    state = random_state(np.random.default_rng(start), LIMITS)
    centre = (state.x, state.y)
    for k, seed in enumerate(seeds, start=1):
        rng = np.random.default_rng(seed)
        t = k * T
        if rng.random() < 0.7:
            broadcast(rng, agent, t, UnicycleState(*centre, 0.0))
        cmd = agent.step(t, state, random_scan(rng))
        check(cmd, state, agent)
        state = model_step(state, cmd.v, cmd.omega, T)
        assert all(math.isfinite(value) for value in state.as_tuple())


@st.composite
def other_params(draw):
    """Draw parameters with other periods, limits and back-track counts."""
    period = draw(st.sampled_from([0.05, 0.1, 0.2, 0.25, 0.5, 1.0]) | st.floats(0.01, 1.0))
    v_max = draw(st.floats(0.1, 300.0))
    limits = MotionLimits(
        v_max=v_max, v_min=-draw(st.floats(0.0, 1.0)) * v_max,
        accel=draw(st.floats(0.01, 100.0)), decel=draw(st.floats(0.01, 100.0)),
        omega_max=draw(st.sampled_from([0.5, 1.0, 1.5, 2.0, 3.0]) | st.floats(0.05, 10.0)))
    b1 = draw(st.integers(0, 5))
    return replace(BASE, period=period, limits=limits, step_min=draw(st.integers(0, 3)),
                   b1=b1, b2=draw(st.integers(0, 5)),
                   backtrack_max_steps=draw(st.integers(b1, 8)),
                   phi_b=draw(st.floats(-math.pi, math.pi)),
                   processing_delay=draw(st.sampled_from([0.0, 0.1, 0.5])),
                   peer_timeout=draw(st.sampled_from([0.5, 1.0, 2.0])) * period,
                   ccr=draw(st.sampled_from([0.0, 5.0, 30.0, 200.0])))


@SETTINGS
@given(params=other_params(), data=st.data(), seeds=st.lists(SEEDS, min_size=5, max_size=40))
def test_commands_within_limits_other_parameters(params, data, seeds):
    """Other periods and limits: the command stays within them too."""
    agent = data.draw(agents(params), 'agent')
    state = random_state(np.random.default_rng(seeds[0]), params.limits)
    for k, seed in enumerate(seeds, start=1):
        rng = np.random.default_rng(seed)
        t = k * params.period
        if rng.random() < 0.5:
            state = random_state(rng, params.limits)
        broadcast(rng, agent, t, state)
        cmd = agent.step(t, state, random_scan(rng))
        check(cmd, state, agent)
        state = model_step(state, cmd.v, cmd.omega, params.period)


@settings(max_examples=300, deadline=None)
@given(seed=SEEDS, goal=st.floats(-4.0, 4.0), stopping=st.floats(-10.0, 100.0))
def test_avoidance_turn_within_max_turn(seed, goal, stopping):
    """The avoidance turn is finite and within +-max_turn whatever the scan."""
    params = AvoidanceParams()
    scan = random_scan(np.random.default_rng(seed))
    ranges, angles = scan if scan is not None else ([], [])
    result = avoid(ranges, angles, goal, params, stopping_distance=stopping)
    assert math.isfinite(result.turn)
    assert abs(result.turn) <= params.max_turn
