"""
Packaging: the package builds and installs as ROS 2 and pip see it.

``colcon build`` (not --symlink-install) into a temporary workspace must give
the layout ``ros2 run`` resolves (lib/consensus_agent/<exe>, the ament index
entry, share/consensus_agent with package.xml and config/), and a wheel must
carry the same data files and console scripts.
"""

import configparser
import importlib.util
import os
from pathlib import Path
import shutil
import subprocess
import sys
import zipfile

import pytest

pytestmark = pytest.mark.slow

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = 'consensus_agent'
CONSOLE_SCRIPTS = ('agent', 'sim', 'fleet', 'swarm', 'consensus-batch', 'consensus-agent',
                   'consensus-sim', 'consensus-swarm')
# What a copy of the source tree leaves out.
IGNORED = shutil.ignore_patterns(
    '.venv', '.venv.lock', '.git', 'build', 'install', 'log', 'out', '__pycache__',
    '*.egg-info', '.pytest_cache', '.hypothesis')


def _clean_env(**extra):
    """Return this environment without ROS workspace variables, plus ``extra``."""
    env = {key: value for key, value in os.environ.items()
           if key not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH')}
    env.update(extra)
    return env


def _run(cmd, cwd, env, timeout=120):
    """Run ``cmd``; fail the test with its output when it does not succeed."""
    proc = subprocess.run(
        cmd, cwd=str(cwd), env=env, timeout=timeout,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.returncode == 0, '%s failed (%d):\n%s' % (
        ' '.join(map(str, cmd)), proc.returncode, proc.stdout[-6000:])
    return proc.stdout


def _source_configs():
    return sorted(path.name for path in (REPO_ROOT / 'config').glob('*.yaml'))


@pytest.fixture(scope='module')
def colcon_prefix(tmp_path_factory):
    """Build the package with colcon in a temporary workspace; return its prefix."""
    if importlib.util.find_spec('colcon_core') is None:
        pytest.skip('colcon is not importable (pip install colcon-common-extensions)')
    work = tmp_path_factory.mktemp('colcon')
    _run([sys.executable, '-c',
          'import sys; from colcon_core.command import main; sys.exit(main())',
          'build', '--base-paths', str(REPO_ROOT),
          '--build-base', str(work / 'build'), '--install-base', str(work / 'install'),
          '--packages-select', PACKAGE, '--event-handlers', 'console_cohesion+'],
         cwd=work, env=_clean_env(), timeout=180)
    install = work / 'install'
    # colcon's default layout is isolated: one prefix per package.
    layout = (install / '.colcon_install_layout').read_text().strip()
    return install / PACKAGE if layout == 'isolated' else install


def test_colcon_install_layout(colcon_prefix):
    for exe in CONSOLE_SCRIPTS:
        path = colcon_prefix / 'lib' / PACKAGE / exe
        assert path.is_file(), 'missing executable %s' % path
        assert os.access(path, os.X_OK), '%s is not executable' % path
    share = colcon_prefix / 'share' / PACKAGE
    assert (share / 'package.xml').is_file()
    assert (colcon_prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / PACKAGE).is_file()
    configs = _source_configs()
    assert configs, 'config/ holds no *.yaml file to install'
    installed = sorted(path.name for path in (share / 'config').glob('*.yaml'))
    assert installed == configs
    for script in (REPO_ROOT / 'scripts').glob('*.sh'):
        path = share / 'scripts' / script.name
        assert path.is_file(), 'missing %s' % path
        assert os.access(path, os.X_OK), '%s is not executable' % path
    site = list(colcon_prefix.glob('lib/python3*/site-packages'))
    assert len(site) == 1, site
    for package in ('consensus_agent', 'consensus_sim'):
        assert (site[0] / package / '__init__.py').is_file()


def test_colcon_install_resolves_with_ament_index(colcon_prefix, tmp_path):
    code = (
        'from ament_index_python.packages import get_package_prefix, '
        'get_package_share_directory\n'
        'print(get_package_prefix(%r))\n'
        'print(get_package_share_directory(%r))\n'
        'import consensus_agent\n'
        'print(consensus_agent.__file__)\n') % (PACKAGE, PACKAGE)
    site = next(colcon_prefix.glob('lib/python3*/site-packages'))
    out = _run([sys.executable, '-c', code], cwd=tmp_path,
               env=_clean_env(AMENT_PREFIX_PATH=str(colcon_prefix),
                              PYTHONPATH=str(site)))
    prefix, share, module = out.strip().splitlines()[-3:]
    assert Path(prefix).resolve() == colcon_prefix.resolve()
    assert Path(share).resolve() == (colcon_prefix / 'share' / PACKAGE).resolve()
    # What `ros2 run consensus_agent agent` would start.
    assert (Path(prefix) / 'lib' / PACKAGE / 'agent').is_file()
    # The installed copy of the package, not the source tree.
    assert Path(module).resolve().is_relative_to(colcon_prefix.resolve())


def test_wheel_carries_data_files_and_scripts(tmp_path):
    source = tmp_path / 'src'
    shutil.copytree(REPO_ROOT, source, ignore=IGNORED)
    dist = tmp_path / 'dist'
    _run([sys.executable, '-m', 'pip', 'wheel', '--no-deps', '--no-build-isolation',
          '--disable-pip-version-check', '-q', '-w', str(dist), str(source)],
         cwd=tmp_path, env=_clean_env())
    wheels = list(dist.glob('consensus_agent-0.1.0-*.whl'))
    assert len(wheels) == 1, wheels
    with zipfile.ZipFile(wheels[0]) as wheel:
        names = set(wheel.namelist())
        entry_points = configparser.ConfigParser()
        entry_points.read_string(
            wheel.read('consensus_agent-0.1.0.dist-info/entry_points.txt').decode())
    data = 'consensus_agent-0.1.0.data/data/'
    expected = {
        data + 'share/ament_index/resource_index/packages/' + PACKAGE,
        data + 'share/consensus_agent/package.xml',
        'consensus_agent/__init__.py',
        'consensus_sim/__init__.py',
    }
    expected |= {data + 'share/consensus_agent/config/' + name for name in _source_configs()}
    expected |= {data + 'share/consensus_agent/scripts/' + path.name
                 for path in (REPO_ROOT / 'scripts').glob('*.sh')}
    assert expected <= names, sorted(expected - names)
    scripts = dict(entry_points['console_scripts'])
    assert set(CONSOLE_SCRIPTS) <= set(scripts), scripts
    assert scripts['agent'] == 'consensus_agent.agent_node:main'
    assert scripts['sim'] == 'consensus_sim.sim_node:main'
    assert scripts['swarm'] == 'consensus_agent.swarm_node:main'
    assert scripts['consensus-batch'] == 'consensus_sim.cli:main'
