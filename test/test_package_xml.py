"""
``package.xml`` against the imports: what rosdep installs is what the code imports.

On an apt-installed ROS 2 Jazzy, ``rosdep install --from-paths`` reads the
package's ``package.xml`` and installs the apt package of each key.  So every
module the installed code imports must map to a declared key, and every
declared key must be something the code imports (or be listed below with the
reason it is there).  The imports are found by walking the source, nothing is
listed by hand but the table from module to key:

* every ``import``, at module level or inside a function, of every module of
  ``consensus_agent/`` and ``consensus_sim/`` (the ``ros/`` subpackages and
  the console entry points of ``setup.py`` included), plus the literal
  modules of ``importlib.import_module('...')`` and ``need('...', extra,
  feature)`` (:func:`consensus_agent.bagfile.need`, how the optional extras
  are loaded), plus the packages named in message type strings such as
  ``'std_msgs/msg/Bool'`` (the agent node imports a type given as a parameter
  by its name);
* the tests' imports (and the pytest plugin ``pytest.ini`` configures)
  against ``test_depend``; ``setup.py``'s own against ``buildtool_depend``.

The rosdep keys were checked against ros/rosdistro (``rosdep/base.yaml``,
``rosdep/python.yaml``, ``jazzy/distribution.yaml``): the ROS packages are
released for Jazzy under their own names, the Python modules have the
``python3-*`` keys of :data:`SYSTEM_KEYS`.  Dependencies that exist only on
PyPI (bags, the live view, the Dask cluster; :data:`PYPI_ONLY`) have no apt
package: they are extras of ``setup.py``, imported inside functions only, and
a fresh interpreter imports every console entry point's module with them
refused by an import hook, as ``test_core_no_ros.py`` refuses ROS.
"""

import ast
import importlib.util
import json
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ElementTree

import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ('consensus_agent', 'consensus_sim')

#: ROS 2 packages the code imports; each is its own rosdep key (released for
#: Jazzy: rclpy; rcl_interfaces for rcl_interfaces, builtin_interfaces,
#: rosgraph_msgs; common_interfaces for the *_msgs and std_srvs; ament_index;
#: ament_lint for ament_flake8 and ament_pep257).
ROS_PACKAGES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'rosgraph_msgs',
                'diagnostic_msgs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'std_msgs',
                'std_srvs', 'visualization_msgs', 'ament_index_python', 'ament_flake8',
                'ament_pep257')
#: Python modules from the system's packages: module -> rosdep key.
SYSTEM_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',                 # the PyYAML distribution
    'matplotlib': 'python3-matplotlib',
    'setuptools': 'python3-setuptools',     # setup.py
    'pytest': 'python3-pytest',             # tests
    'hypothesis': 'python3-hypothesis',     # tests (property tests)
}
#: Every module with a rosdep key: module -> key.
MODULE_KEYS = dict({name: name for name in ROS_PACKAGES}, **SYSTEM_KEYS)
#: ``install_requires`` of setup.py (pip distribution names) -> the same module's key.
PIP_KEYS = {'numpy': 'python3-numpy', 'pyyaml': 'python3-yaml',
            'matplotlib': 'python3-matplotlib'}
#: Modules only on PyPI: module -> (extra of setup.py, distribution, rosdep key of a
#: pip install where rosdistro has one, for the docs; never an exec_depend).
PYPI_ONLY = {
    'rosbags': ('bag', 'rosbags', 'python3-rosbags-pip'),
    'mcap': ('bag', 'mcap', ''),
    'mcap_ros2': ('bag', 'mcap-ros2-support', 'mcap-ros2-support'),
    'foxglove': ('live', 'foxglove-sdk', ''),
    'dask': ('cluster', 'dask', ''),
    'distributed': ('cluster', 'dask', ''),             # dask[distributed]
    'dask_jobqueue': ('cluster', 'dask-jobqueue', ''),
    'numba': ('fast', 'numba', ''),         # the compiled laser kernel (no rosdep key)
}
#: Declared but imported by no module of the packages, and why they are declared.
NOT_IMPORTED = {
    'ament_index_python': 'scripts/run_robot_agent.sh (installed to share/consensus_agent/'
                          'scripts) finds the agent executable with get_package_prefix',
}
#: Packages the code may name at run time that are not dependencies, and why.
OPTIONAL_AT_RUNTIME = {
    'rosaria2': "bumper_type's default rosaria2/msg/BumperState: imported by name only "
                'when bumper_topic is set; rosaria2 is not released for Jazzy (built from '
                'source beside its driver, where the agent runs)',
}
#: Modules some tests import only when they are there (they skip otherwise), and why.
TEST_OPTIONAL = {
    'websockets': 'the live-view client of test_live.py (the live extra)',
    'google': "protobuf, the live-view client's decoder (the live extra)",
    'colcon_core': 'test_packaging.py builds with colcon when it is importable',
    'rosaria2': "test_bumper_rosaria2.py's driver: rosaria2/msg/BumperState of "
                'test/interfaces, built by scripts/build_test_interfaces.sh',
}
#: A message, service or action type by name: package/msg/Type.
TYPE_NAME = re.compile(r'^([a-z][a-z0-9_]*)/(?:msg|srv|action)/[A-Z][A-Za-z0-9]*$')
STDLIB = frozenset(sys.stdlib_module_names)


# ------------------------------------------------------------------ the scanner

def _function_level_nodes(tree: ast.AST):
    """Return the ids of every node that lies inside a function or lambda."""
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            for child in ast.walk(node):
                if child is not node:
                    inside.add(id(child))
    return inside


def _call_name(func: ast.AST) -> str:
    if isinstance(func, ast.Name):
        return func.id
    if isinstance(func, ast.Attribute):
        return func.attr
    return ''


def imports(path: Path):
    """
    Yield ``(line, top-level module, lazy, how)`` of every import in a file.

    ``lazy`` is true inside a function.  ``how``: ``import`` for a statement,
    ``dynamic`` for ``importlib.import_module``/``need`` with a literal module,
    ``type`` for a package named in a message type string.  Relative imports
    are the package's own and are skipped.
    """
    tree = ast.parse(path.read_text(), str(path))
    inside = _function_level_nodes(tree)
    for node in ast.walk(tree):
        lazy = id(node) in inside
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name.split('.')[0], lazy, 'import'
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, node.module.split('.')[0], lazy, 'import'
        elif isinstance(node, ast.Call) and _call_name(node.func) in ('import_module', 'need') \
                and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            yield node.lineno, node.args[0].value.split('.')[0], lazy, 'dynamic'
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = TYPE_NAME.match(node.value)
            if match:
                yield node.lineno, match.group(1), True, 'type'


def _module_files():
    """Return {dotted name: path} of every module of both packages."""
    out = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob('*.py')):
            parts = list(path.relative_to(REPO).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts = parts[:-1]
            out['.'.join(parts)] = path
    return out


MODULES = _module_files()
TEST_FILES = sorted((REPO / 'test').glob('*.py'))
#: The tests' own helper modules (imported by name from the test folder).
TEST_HELPERS = frozenset(path.stem for path in TEST_FILES)


def _third_party(top: str) -> bool:
    return top not in STDLIB and top not in PACKAGES and top != '__future__'


def _found(paths):
    """Return [(path, line, top, lazy, how)] of every third-party import in ``paths``."""
    return [(path, line, top, lazy, how) for path in paths
            for line, top, lazy, how in imports(path) if _third_party(top)]


def _where(items) -> str:
    return ', '.join('%s:%d' % (path.relative_to(REPO), line) for path, line, *_ in items)


# ------------------------------------------------------------------ package.xml, setup.py

def _manifest():
    """Return {tag: [key, ...]} of the dependency tags of package.xml, and the root."""
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    tags = {}
    for element in root:
        if element.tag.endswith('depend'):
            tags.setdefault(element.tag, []).append(element.text.strip())
    return tags, root


def _setup_keywords():
    """Return the literal keyword arguments of setup() in setup.py."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and _call_name(node.func) == 'setup':
            out = {}
            for keyword in node.keywords:
                try:
                    out[keyword.arg] = ast.literal_eval(keyword.value)
                except ValueError:
                    pass
            return out
    raise AssertionError('setup.py calls no setup()')


def _distribution(requirement: str) -> str:
    """Return the distribution name of a requirement (``dask[distributed]>=1`` -> dask)."""
    return re.split(r'[\[<>=!~; ]', requirement, maxsplit=1)[0].strip().lower()


def _entry_point_modules():
    """Return the modules of the console scripts of setup.py, sorted."""
    scripts = _setup_keywords()['entry_points']['console_scripts']
    return sorted({line.split('=', 1)[1].split(':', 1)[0].strip() for line in scripts})


def _module_closure(start: str):
    """Return the package modules that ``start`` imports at module level, transitively."""
    seen, todo = set(), [start]
    while todo:
        name = todo.pop()
        if name in seen or name not in MODULES:
            continue
        seen.add(name)
        tree = ast.parse(MODULES[name].read_text())
        inside = _function_level_nodes(tree)
        for node in ast.walk(tree):
            if id(node) in inside:
                continue
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets = [node.module] + ['%s.%s' % (node.module, a.name) for a in node.names]
            for target in targets:
                parts = target.split('.')
                # A module imports its parent packages too.
                todo.extend('.'.join(parts[:i]) for i in range(1, len(parts) + 1))
    return seen


TAGS, ROOT = _manifest()
EXEC_KEYS = set(TAGS.get('exec_depend', [])) | set(TAGS.get('depend', []))
TEST_KEYS = set(TAGS.get('test_depend', [])) | set(TAGS.get('depend', []))
BUILD_KEYS = set(TAGS.get('buildtool_depend', [])) | set(TAGS.get('build_depend', [])) | \
    set(TAGS.get('depend', []))
CODE_IMPORTS = _found(MODULES.values())


# ------------------------------------------------------------------ the tests

def test_the_manifest_is_format_3_of_this_package():
    assert ROOT.tag == 'package' and ROOT.get('format') == '3'
    assert ROOT.findtext('name') == 'consensus_agent'
    assert ROOT.find('export/build_type').text == 'ament_python'
    for tag, keys in TAGS.items():
        assert len(keys) == len(set(keys)), '%s declared twice: %s' % (tag, keys)


def test_every_module_the_code_imports_has_a_declared_key():
    unknown = [item for item in CODE_IMPORTS
               if item[2] not in MODULE_KEYS and item[2] not in PYPI_ONLY
               and item[2] not in OPTIONAL_AT_RUNTIME]
    assert unknown == [], (
        'imports of modules this test has no rosdep key for (add the module and its key '
        'from rosdistro to MODULE_KEYS, or to PYPI_ONLY as an extra): %s'
        % sorted({'%s (%s)' % (item[2], _where([item])) for item in unknown}))
    missing = {}
    for item in CODE_IMPORTS:
        key = MODULE_KEYS.get(item[2])
        if key is not None and key not in EXEC_KEYS:
            missing.setdefault(key, []).append(item)
    assert missing == {}, 'not declared as <exec_depend> in package.xml: %s' % '; '.join(
        '%s (imported at %s)' % (key, _where(items)) for key, items in sorted(missing.items()))


def test_every_declared_exec_depend_is_imported_or_has_a_reason():
    imported = {MODULE_KEYS[item[2]] for item in CODE_IMPORTS if item[2] in MODULE_KEYS}
    unused = EXEC_KEYS - imported - set(NOT_IMPORTED)
    assert unused == set(), 'declared but imported by no module: %s' % sorted(unused)
    for key in NOT_IMPORTED:
        assert key in EXEC_KEYS, 'NOT_IMPORTED lists %s, which is not declared' % key
        assert key not in imported, '%s is imported now; drop it from NOT_IMPORTED' % key


def test_the_known_dependencies_of_the_nodes_are_declared():
    """The ones issue 13 found missing, and the core ones, stated once more by name."""
    for key in ('rclpy', 'rcl_interfaces', 'diagnostic_msgs', 'std_srvs', 'geometry_msgs',
                'nav_msgs', 'sensor_msgs', 'std_msgs', 'python3-numpy', 'python3-yaml'):
        imported = [item for item in CODE_IMPORTS if MODULE_KEYS.get(item[2]) == key]
        if imported:
            assert key in EXEC_KEYS, key


def test_no_pypi_only_module_is_a_rosdep_dependency():
    declared = {key for keys in TAGS.values() for key in keys}
    for module, (_, distribution, pip_key) in PYPI_ONLY.items():
        assert module not in declared and distribution not in declared
        assert not pip_key or pip_key not in declared, pip_key


def test_pypi_only_modules_are_imported_lazily_and_are_extras():
    used = [item for item in CODE_IMPORTS if item[2] in PYPI_ONLY]
    assert {item[2] for item in used} >= {'rosbags', 'mcap', 'foxglove', 'distributed'}, \
        'the scanner no longer sees the extras being imported: %s' % used
    eager = [item for item in used if not item[3]]
    assert eager == [], 'PyPI-only modules imported at module level: %s' % _where(eager)
    extras = {name: {_distribution(r) for r in requirements}
              for name, requirements in _setup_keywords()['extras_require'].items()}
    for _, _, module, _, _ in used:
        extra, distribution, _ = PYPI_ONLY[module]
        assert distribution in extras.get(extra, set()), \
            '%s (%s) is not in the %r extra of setup.py' % (module, distribution, extra)


def test_the_entry_points_never_import_a_pypi_only_module_at_module_level():
    """Not even through a module of ours they import (lazy everywhere they reach)."""
    modules = _entry_point_modules()
    assert {'consensus_agent.ros.agent_node', 'consensus_sim.ros.sim_node',
            'consensus_agent.ros.fleet'} <= set(modules)
    for start in modules:
        closure = _module_closure(start)
        assert start in closure and len(closure) > 3, (start, closure)
        eager = [item for name in sorted(closure)
                 for item in _found([MODULES[name]]) if item[2] in PYPI_ONLY and not item[3]]
        assert eager == [], '%s imports at module level: %s' % (start, _where(eager))


def test_install_requires_are_the_python_exec_depends():
    requires = {_distribution(r) for r in _setup_keywords()['install_requires']}
    unknown = requires - set(PIP_KEYS)
    assert unknown == set(), 'install_requires without a rosdep key here: %s' % unknown
    python_keys = {key for key in EXEC_KEYS if key.startswith('python3-')}
    assert {PIP_KEYS[r] for r in requires} == python_keys
    assert not requires & {d for _, d, _ in PYPI_ONLY.values()}


def test_setup_py_imports_are_build_tools():
    found = _found([REPO / 'setup.py'])
    assert {item[2] for item in found} == {'setuptools'}
    for item in found:
        assert MODULE_KEYS[item[2]] in BUILD_KEYS, \
            '%s: declare <buildtool_depend>%s</buildtool_depend>' % (
                _where([item]), MODULE_KEYS[item[2]])


def test_what_the_tests_import_is_declared():
    found = [item for item in _found(TEST_FILES) if item[2] not in TEST_HELPERS
             and item[2] not in PYPI_ONLY and item[2] not in TEST_OPTIONAL]
    unknown = sorted({'%s (%s)' % (item[2], _where([item])) for item in found
                      if item[2] not in MODULE_KEYS})
    assert unknown == [], 'test imports without a key here: %s' % unknown
    missing = sorted({'%s (%s)' % (MODULE_KEYS[item[2]], _where([item])) for item in found
                      if MODULE_KEYS[item[2]] not in TEST_KEYS | EXEC_KEYS})
    assert missing == [], 'declare <test_depend> for: %s' % missing
    lazy_optional = [item for item in _found(TEST_FILES)
                     if item[2] in TEST_OPTIONAL and not item[3]]
    assert lazy_optional == [], 'optional test modules imported at module level: %s' % \
        _where(lazy_optional)


def test_the_pytest_plugins_of_pytest_ini_are_declared():
    """pytest.ini sets a per-test timeout: that is the pytest-timeout plugin, not an import."""
    ini = (REPO / 'pytest.ini').read_text()
    if re.search(r'^timeout\s*=', ini, re.MULTILINE):
        assert 'python3-pytest-timeout' in TEST_KEYS


def test_the_ros_keys_are_packages_of_this_install():
    """Each ROS key names a package in the ament index (AMENT_PREFIX_PATH or this venv)."""
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if p] + [Path(sys.prefix)]
    indexes = [p / 'share' / 'ament_index' / 'resource_index' / 'packages' for p in prefixes]
    indexes = [index for index in indexes if index.is_dir()]
    if not indexes:
        pytest.skip('no ament index here (run scripts/bootstrap.sh)')
    declared = {key for keys in TAGS.values() for key in keys}
    for key in sorted(set(ROS_PACKAGES) & declared):
        assert any((index / key).exists() for index in indexes), \
            '%s is in no ament index of %s' % (key, indexes)


#: The snapshot of ros/rosdistro's rosdep data of the declared keys (its README.md).
ROSDEP_SNAPSHOT = REPO / 'test' / 'fixtures' / 'rosdep'
ROSDEP_DISTRO = 'jazzy'
#: The platform to resolve for against the snapshot: Jazzy's Ubuntu, whatever this machine is.
ROSDEP_OS = 'ubuntu:noble'
DECLARED_KEYS = sorted({key for keys in TAGS.values() for key in keys})
REGENERATE = ('run scripts/update_rosdep_snapshot.py with a clone of ros/rosdistro '
              '(see test/fixtures/rosdep/README.md)')


def _snapshot_record():
    return yaml.safe_load((ROSDEP_SNAPSHOT / 'snapshot.yaml').read_text())


def _rosdep_from_snapshot(home: Path):
    """
    Return the command, environment and platform option of rosdep on the snapshot.

    The sources list and the index are the snapshot's files (``file://``);
    ``rosdep update`` fills a sources cache under ``home`` (ROS_HOME), so
    nothing is downloaded and the user's own cache stays untouched.
    """
    sources = home / 'sources.list.d'
    sources.mkdir(parents=True)
    template = (ROSDEP_SNAPSHOT / 'sources.list.in').read_text()
    (sources / '20-snapshot.list').write_text(
        template.replace('@SNAPSHOT@', ROSDEP_SNAPSHOT.as_uri()))
    env = dict(os.environ, ROS_HOME=str(home), ROSDEP_SOURCE_PATH=str(sources),
               ROSDISTRO_INDEX_URL=(ROSDEP_SNAPSHOT / 'index-v4.yaml').as_uri(),
               ROS_DISTRO=ROSDEP_DISTRO, ROS_PYTHON_VERSION='3')
    command = [sys.executable, '-m', 'rosdep2']
    proc = subprocess.run([*command, 'update', '--rosdistro', ROSDEP_DISTRO], env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    read = re.findall(r'^(?:Hit|Query rosdistro index) (\S+)', proc.stdout, re.MULTILINE)
    assert read and all(url.startswith('file://') for url in read), proc.stdout
    return command, env, ['--os=%s' % ROSDEP_OS]


def _resolved(output: str):
    """Return {key: [installer, package, ...]} of the output of ``rosdep resolve``."""
    out, key = {}, None
    for line in output.splitlines():
        match = re.match(r'^#ROSDEP\[(.+)\]$', line)
        if match:
            key = match.group(1)
            out[key] = []
        elif key is not None and line.strip():
            out[key].append(line.strip().lstrip('#'))
    return out


def test_rosdep_resolves_every_key(tmp_path):
    """
    Resolve every declared key with rosdep, as ``rosdep install`` would.

    On a machine with rosdep and its cache (``rosdep update``) that is what
    is used.  Else this venv's rosdep (requirements-dev.txt) runs on the
    snapshot of ros/rosdistro in test/fixtures/rosdep, offline, for Jazzy on
    Ubuntu Noble.
    """
    rosdep = shutil.which('rosdep')
    home = Path(os.environ.get('ROS_HOME', Path.home() / '.ros'))
    if rosdep is not None and (home / 'rosdep' / 'sources.cache').is_dir():
        command, env, platform = [rosdep], None, []
    elif importlib.util.find_spec('rosdep2') is not None:
        command, env, platform = _rosdep_from_snapshot(tmp_path / 'ros_home')
    else:
        pytest.skip('rosdep is not installed (.venv/bin/python -m pip install -r '
                    'requirements-dev.txt)')

    def resolve(keys):
        return subprocess.run([*command, 'resolve', '--rosdistro', ROSDEP_DISTRO, *platform,
                               *keys], env=env, capture_output=True, text=True, timeout=120)

    proc = resolve(DECLARED_KEYS)
    resolved = _resolved(proc.stdout)
    unresolved = [key for key in DECLARED_KEYS if len(resolved.get(key, [])) < 2]
    assert proc.returncode == 0 and unresolved == [], \
        'rosdep resolves no package for %s:\n%s' % (unresolved, proc.stderr[-3000:])
    ros_keys = sorted(set(ROS_PACKAGES) & set(DECLARED_KEYS))
    apt_name = 'ros-%s-' % ROSDEP_DISTRO
    wrong = {key: resolved[key] for key in ros_keys
             if not all(name.startswith(apt_name) for name in resolved[key][1:])}
    assert wrong == {}, 'ROS keys not resolved to %s* packages: %s' % (apt_name, wrong)
    system = {key: resolved[key] for key in DECLARED_KEYS
              if key not in ros_keys and any(n.startswith(apt_name) for n in resolved[key])}
    assert system == {}, 'system keys resolved to ROS packages: %s' % system
    # A key upstream does not have fails, so the check above can.
    typo = resolve(['rclpy', 'python3-nunpy'])
    assert typo.returncode != 0 and "'python3-nunpy'" in typo.stderr, typo.stdout + typo.stderr


def test_the_rosdep_snapshot_is_in_step_with_package_xml():
    """The snapshot was taken for exactly package.xml's keys, each where it says."""
    record = _snapshot_record()
    keys = record['keys']
    added = sorted(set(DECLARED_KEYS) - set(keys))
    removed = sorted(set(keys) - set(DECLARED_KEYS))
    assert added == removed == [], (
        'test/fixtures/rosdep is not in step with package.xml (declared since: %s; no longer '
        'declared: %s): %s' % (added, removed, REGENERATE))
    assert record['repository'] == 'https://github.com/ros/rosdistro'
    assert re.fullmatch(r'[0-9a-f]{40}', record['commit']), record['commit']
    assert record['distro'] == ROSDEP_DISTRO
    files = {name: yaml.safe_load((ROSDEP_SNAPSHOT / name).read_text())
             for name in record['files'] if name.endswith('.yaml')}
    distribution = '%s/distribution.yaml' % ROSDEP_DISTRO
    # Every data file carries the commit it was copied from.
    for name in files:
        assert record['commit'] in (ROSDEP_SNAPSHOT / name).read_text(), name
    released = {package for name, repository in files[distribution]['repositories'].items()
                for package in repository['release'].get('packages') or [name]}
    index = files['index-v4.yaml']['distributions'][ROSDEP_DISTRO]
    assert index['distribution'] == [distribution]

    def has(name, key):
        return key in released if name == distribution else key in files[name]

    rosdep_files = [name for name in files if name.startswith('rosdep/')]
    wrong = [key for key, name in keys.items() if name is not None and not has(name, key)]
    assert wrong == [], 'not in the snapshot file snapshot.yaml names: %s (%s)' % (
        wrong, REGENERATE)
    found_after_all = [key for key, name in keys.items() if name is None
                       and any(has(other, key) for other in rosdep_files + [distribution])]
    assert found_after_all == [], 'listed as missing upstream but in the snapshot: %s' % \
        found_after_all
    sources = (ROSDEP_SNAPSHOT / 'sources.list.in').read_text()
    assert sorted(re.findall(r'^yaml @SNAPSHOT@/(\S+)$', sources, re.MULTILINE)) == \
        sorted(rosdep_files)


REFUSE_EXTRAS = textwrap.dedent("""
    import importlib, json, sys

    BLOCKED = tuple(sys.argv[1].split(','))

    class Refuse:
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in BLOCKED:
                raise ImportError(f'{name} is only on PyPI: not available here')
            return None

    sys.meta_path.insert(0, Refuse())
    failed = {}
    for name in sys.argv[2:]:
        try:
            importlib.import_module(name)
        except Exception as exc:
            failed[name] = '%s: %s' % (type(exc).__name__, exc)
    print(json.dumps({'failed': failed,
                      'loaded': sorted({m.split('.')[0] for m in sys.modules})}))
""")


@pytest.mark.ros
def test_every_entry_point_imports_with_the_pypi_only_modules_refused():
    modules = _entry_point_modules()
    proc = subprocess.run([sys.executable, '-c', REFUSE_EXTRAS, ','.join(PYPI_ONLY),
                           *modules], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report['failed'] == {}
    assert not set(report['loaded']) & set(PYPI_ONLY)
    assert {'rclpy', 'consensus_agent', 'consensus_sim'} <= set(report['loaded'])
    # What the nodes load of the table is declared (dynamic imports included).
    loaded = [m for m in report['loaded'] if m in MODULE_KEYS]
    assert [m for m in loaded if MODULE_KEYS[m] not in EXEC_KEYS] == []


def test_the_scanner_sees_lazy_dynamic_and_named_imports(tmp_path):
    """The scan finds what the checks above need, so they can fail."""
    module = tmp_path / 'sneaky.py'
    module.write_text(textwrap.dedent("""
        import numpy
        from . import sibling
        T = 'std_srvs/srv/Trigger'

        def f():
            import rclpy
            from rosbags.highlevel import AnyReader
            need('mcap.records', 'bag', 'reading')
            return importlib.import_module('foxglove.channels')
    """))
    assert sorted((top, lazy, how) for _, top, lazy, how in imports(module)) == [
        ('foxglove', True, 'dynamic'), ('mcap', True, 'dynamic'), ('numpy', False, 'import'),
        ('rclpy', True, 'import'), ('rosbags', True, 'import'), ('std_srvs', True, 'type')]
