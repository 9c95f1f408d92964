"""Seeded loss and delay in the receive path."""

from consensus_agent.link_emulation import LinkEmulation, LinkEmulator
import pytest


def test_a_perfect_link_passes_everything_at_once():
    link = LinkEmulator(LinkEmulation())
    assert not link.emulation.active
    for k in range(5):
        assert link.offer(1, k, now=float(k))
    assert link.due(4.0) == [0, 1, 2, 3, 4]
    assert link.dropped == 0 and len(link) == 0


def test_delay_holds_messages_back_in_order():
    link = LinkEmulator(LinkEmulation(delay_s=0.2))
    link.offer(1, 'a', now=1.0)
    link.offer(2, 'b', now=1.1)
    assert link.due(1.19) == []
    assert link.due(1.2) == ['a']
    assert link.due(1.35) == ['b']


def test_jitter_stays_within_its_bounds():
    link = LinkEmulator(LinkEmulation(delay_s=0.1, jitter_s=0.05, seed=3))
    for k in range(200):
        link.offer(1, k, now=0.0)
    assert link.due(0.0999) == []
    assert sorted(link.due(0.15)) == list(range(200))


def test_loss_rate_is_near_the_probability_and_seeded():
    def run(seed):
        link = LinkEmulator(LinkEmulation(drop_probability=0.3, seed=seed))
        return [link.offer(1, k, now=0.0) for k in range(5000)], link
    kept, link = run(7)
    assert 0.27 < link.dropped / link.offered < 0.33
    assert run(7)[0] == kept
    assert run(8)[0] != kept


def test_a_silent_peer_never_gets_through():
    link = LinkEmulator(LinkEmulation(silent_peers=frozenset({2})))
    assert not link.offer(2, 'x', now=0.0)
    assert link.offer(3, 'y', now=0.0)
    assert link.due(1.0) == ['y']


def test_clear_forgets_held_messages():
    link = LinkEmulator(LinkEmulation(delay_s=1.0))
    link.offer(1, 'x', now=0.0)
    link.clear()
    assert link.due(5.0) == []


@pytest.mark.parametrize('kwargs', [{'drop_probability': 1.5}, {'drop_probability': -0.1},
                                    {'delay_s': -1.0}, {'jitter_s': -0.1}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        LinkEmulation(**kwargs)
