"""
Code style check with ament_flake8, as ``colcon test`` runs it.

ament's flake8 configuration: 99 columns, Google import order, single quotes,
flake8-builtins, flake8-comprehensions, flake8-docstrings.
"""

from ament_flake8.main import main_with_errors
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch, repo_root, lint_paths):
    assert {'consensus_agent', 'consensus_sim', 'test', 'setup.py'} <= set(lint_paths)
    assert not {'.venv', 'build', 'install', 'log', 'out'} & set(lint_paths)
    monkeypatch.chdir(repo_root)
    rc, errors = main_with_errors(argv=lint_paths)
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
