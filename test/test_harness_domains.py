"""
The DDS tests' domains under pytest-xdist never meet.

scripts/test.sh runs the suite on two workers: each worker's in-process nodes
use a session domain of its own (test/conftest.py), and harness.free_domain
hands each worker its own share of 1..99, never a session domain.
"""

import os
import subprocess
import sys
import textwrap

import harness


def _domains(monkeypatch, worker, count, session, taken, draws=40):
    monkeypatch.setenv('PYTEST_XDIST_WORKER', worker)
    monkeypatch.setenv('PYTEST_XDIST_WORKER_COUNT', str(count))
    monkeypatch.setenv('ROS_DOMAIN_ID', session)
    monkeypatch.setenv('CONSENSUS_TEST_SESSION_DOMAINS', taken)
    monkeypatch.setattr(harness, '_USED_DOMAINS', [])
    return [harness.free_domain() for _ in range(draws)]      # a share holds 49 or 50


def test_two_workers_draw_from_disjoint_shares(monkeypatch):
    first = _domains(monkeypatch, 'gw0', 2, '150', '150,151')
    second = _domains(monkeypatch, 'gw1', 2, '151', '150,151')
    assert first and second
    assert all(d % 2 == 0 for d in first)
    assert all(d % 2 == 1 for d in second)
    assert not set(first) & set(second)
    assert len(set(first)) == len(first)            # never twice in one process
    assert all(1 <= d <= 99 for d in first + second)


def test_a_session_domain_of_any_worker_is_never_handed_out(monkeypatch):
    # A user's own low ROS_DOMAIN_ID: worker 1 runs on 43, worker 0 on 42.
    # Each worker's whole share drawn: every domain of it but the sessions'.
    drawn = _domains(monkeypatch, 'gw0', 2, '42', '42,43', draws=48)
    assert sorted(drawn) == [d for d in range(2, 100, 2) if d != 42]
    drawn = _domains(monkeypatch, 'gw1', 2, '43', '42,43', draws=49)
    assert sorted(drawn) == [d for d in range(1, 100, 2) if d != 43]


def test_without_xdist_every_domain_but_the_sessions_can_be_drawn(monkeypatch):
    monkeypatch.delenv('PYTEST_XDIST_WORKER', raising=False)
    monkeypatch.delenv('PYTEST_XDIST_WORKER_COUNT', raising=False)
    monkeypatch.delenv('CONSENSUS_TEST_SESSION_DOMAINS', raising=False)
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    monkeypatch.setattr(harness, '_USED_DOMAINS', [])
    drawn = [harness.free_domain() for _ in range(98)]
    assert sorted(drawn) == [d for d in range(1, 100) if d != 7]


def test_a_used_up_share_is_handed_out_again_but_the_newest(monkeypatch):
    drawn = _domains(monkeypatch, 'gw1', 2, '151', '150,151', draws=50 + 30)
    first, again = drawn[:50], drawn[50:]
    assert sorted(first) == list(range(1, 100, 2))  # the whole share once, first
    recent = first[-harness.KEEP_RECENT:]
    assert not set(again[:50 - harness.KEEP_RECENT]) & set(recent)
    assert len(set(again)) == len(again)
    assert all(d % 2 == 1 for d in again)


def test_each_worker_gets_a_session_domain_of_its_own(tmp_path):
    """The conftest gives worker N the session's domain + N and records them all."""
    probe = tmp_path / 'test_probe.py'
    probe.write_text(textwrap.dedent("""
        import os

        def test_probe():
            print('DOMAIN', os.environ['ROS_DOMAIN_ID'],
                  os.environ['CONSENSUS_TEST_SESSION_DOMAINS'])
    """))
    for name in ('conftest.py', 'harness.py'):           # the conftest imports harness
        (tmp_path / name).write_text(open(os.path.join(os.path.dirname(__file__), name)).read())
    seen = {}
    for worker in ('gw0', 'gw1'):
        env = dict(os.environ, ROS_DOMAIN_ID='200', PYTEST_XDIST_WORKER=worker,
                   PYTEST_XDIST_WORKER_COUNT='2')
        env.pop('CONSENSUS_TEST_BASE_DOMAIN', None)
        env.pop('CONSENSUS_TEST_SESSION_DOMAINS', None)
        out = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-s', '-p', 'no:xdist',
                              '-p', 'no:cacheprovider', '-c', os.devnull, str(probe)],
                             cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
        line = next(x for x in out.stdout.splitlines() if x.startswith('DOMAIN'))
        seen[worker] = line.split()[1:]
    assert seen == {'gw0': ['200', '200,201'], 'gw1': ['201', '200,201']}
