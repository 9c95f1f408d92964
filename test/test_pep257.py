"""
Docstring check with ament_pep257, as ``colcon test`` runs it.

ament's convention: pydocstyle with D100-D107, D203, D212 and D404 ignored, so
a multi-line docstring starts its summary on the second line (D213) and a
summary is in the imperative mood (D401).
"""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch, repo_root, lint_paths):
    monkeypatch.chdir(repo_root)
    rc = main(argv=lint_paths)
    assert rc == 0, 'Found code style errors / warnings'
