"""Unit tests of consensus_agent.group: agents stepped together, zones, split groups."""

from consensus_agent.geometry import box_polygon, PolygonSet
from consensus_agent.group import AgentGroup, open_links
from consensus_agent.scenario_loader import load_scenario
from consensus_sim.bases import Bases
from consensus_sim.batch import simulate
import numpy as np
import pytest


@pytest.fixture(scope='module')
def case_c():
    return load_scenario('case_c_5pct')


def test_open_links_closes_links_of_senders_and_receivers_in_a_zone():
    zones = PolygonSet([box_polygon(0.0, 1.0, 0.0, 1.0)])
    receivers = np.array([[0.5, 0.5], [5.0, 5.0]])       # the first is inside
    senders = np.array([[6.0, 6.0], [0.2, 0.2], [7.0, 7.0]])   # the second is inside
    hears = np.array([[True, True, False], [True, True, True]])
    links, closed = open_links(zones, receivers, senders, hears)
    assert links.tolist() == [[False, False, False], [True, False, True]]
    assert closed == 3                  # two of the first receiver, one of the second


def test_open_links_without_zones_keeps_every_link():
    hears = np.array([[True, False]])
    links, closed = open_links(PolygonSet([]), np.zeros((1, 2)), np.zeros((2, 2)), hears)
    assert links.tolist() == [[True, False]] and closed == 0


def test_remote_neighbours_and_listeners_follow_the_adjacency(case_c):
    group = AgentGroup(case_c, 'backtracking', [1, 2, 3])
    adjacency = np.asarray(case_c.adjacency, dtype=bool)
    heard = {j + 1 for i in (0, 1, 2) for j in np.nonzero(adjacency[i])[0]} - {1, 2, 3}
    hearing = {i + 1 for i in range(6) if adjacency[i, :3].any()} - {1, 2, 3}
    assert set(group.remote_neighbours) == heard and heard
    assert set(group.remote_listeners) == hearing and hearing
    whole = AgentGroup(case_c, 'backtracking')
    assert whole.ids == (1, 2, 3, 4, 5, 6)
    assert whole.remote_neighbours == () and whole.remote_listeners == ()


@pytest.mark.parametrize('ids', [[], [0], [7], [1, 1]])
def test_bad_ids_are_refused(case_c, ids):
    with pytest.raises(ValueError, match='ids must be distinct robots'):
        AgentGroup(case_c, 'backtracking', ids)


def test_an_unknown_behaviour_is_refused(case_c):
    with pytest.raises(ValueError, match='unknown behaviour'):
        AgentGroup(case_c, 'wander')


def run_split(scenario, behaviour, parts, steps):
    """Step ``parts`` (lists of ids) as separate groups that trade their rows."""
    bases = Bases(scenario)
    groups = [AgentGroup(scenario, behaviour, ids) for ids in parts]
    states = [bases.as_array()]
    dropped = 0
    for k in range(1, steps + 1):
        t = (k - 1) * scenario.step_s
        now = bases.as_array()
        scans = bases.scan()
        commands = np.empty((scenario.n, 2))
        for group in groups:
            rows = [i - 1 for i in group.ids]
            remote = [j - 1 for j in group.remote_neighbours]
            out = group.step(t, now[rows], scans[rows], bases.world.angles,
                             remote=([j + 1 for j in remote], [t] * len(remote),
                                     now[remote, :2]))
            commands[rows] = out.commands
            dropped += out.dropped_in_zone
        bases.apply(commands.tolist())
        states.append(bases.as_array())
    return np.array(states), dropped


def test_groups_that_trade_rows_equal_the_batch_simulator(case_c):
    steps = 250
    reference = simulate(case_c, 'backtracking', steps=steps, early_stop=False)
    split, dropped = run_split(case_c, 'backtracking', [[1, 4], [2, 3, 6], [5]], steps)
    np.testing.assert_array_equal(split, reference.states)
    assert dropped > 0                  # the run met the zones: the filter was exercised


def test_own_stamp_dates_the_hosted_agents_broadcasts(case_c):
    group = AgentGroup(case_c, 'backtracking', [1, 2])
    states = Bases(case_c).as_array()[:2]
    group.step(1.0, states, None, None, own_stamp=0.8)
    agent = group.agents[0]                    # robot 1 hears robot 2 in case C
    delay = agent.params.link_delays[2]
    assert 2 in dict(agent.heard(0.8 + delay))
    assert 2 not in dict(agent.heard(0.79 + delay))     # nothing stamped before 0.8


def test_scans_given_as_a_function_are_cast_once_when_read_and_equal_the_arrays(case_c):
    bases = Bases(case_c)
    eager = AgentGroup(case_c, 'backtracking')
    lazy = AgentGroup(case_c, 'backtracking')
    angles = bases.world.angles
    asked_in_all = 0
    for k in range(1, 201):
        t = (k - 1) * case_c.step_s
        now, scans = bases.as_array(), bases.scan()
        asked = []

        def source(row, scans=scans, asked=asked):
            asked.append(row)
            return scans[row]
        a = eager.step(t, now, scans, angles)
        b = lazy.step(t, now, source, angles)
        np.testing.assert_array_equal(b.commands, a.commands)
        np.testing.assert_array_equal(b.modes, a.modes)
        assert len(asked) == len(set(asked))          # each scan cast at most once
        asked_in_all += len(asked)
        bases.apply(a.commands.tolist())
    # Some steps read scans, and some agents' steps did not need theirs.
    assert 0 < asked_in_all < 200 * case_c.n
