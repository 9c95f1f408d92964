"""
The core and the batch simulator run with no ROS at all.

A fresh interpreter is given an import hook that refuses every ROS module;
it imports every core module, runs a batch simulation and reports what it
imported.
"""

import json
from pathlib import Path
import subprocess
import sys
import textwrap

REPO = Path(__file__).resolve().parent.parent

SCRIPT = textwrap.dedent("""
    import importlib, json, pkgutil, sys

    BLOCKED = ('rclpy', 'rcl_interfaces', 'geometry_msgs', 'nav_msgs', 'sensor_msgs',
               'std_msgs', 'visualization_msgs', 'rosgraph_msgs', 'builtin_interfaces',
               'diagnostic_msgs', 'rosidl_runtime_py', 'ament_index_python')
    ROS_SHELLS = ('consensus_agent.agent_node', 'consensus_agent.ros_interface',
                  'consensus_agent.swarm_node', 'consensus_agent.swarm_topics',
                  'consensus_sim.sim_node')

    class Refuse:
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in BLOCKED:
                raise ImportError(f'ROS module {name} is not available here')
            return None

    sys.meta_path.insert(0, Refuse())
    import consensus_agent, consensus_sim
    imported = []
    for package in (consensus_agent, consensus_sim):
        for info in pkgutil.iter_modules(package.__path__, package.__name__ + '.'):
            if info.name in ROS_SHELLS or info.name.endswith('__main__'):
                continue
            importlib.import_module(info.name)
            imported.append(info.name)
    from consensus_agent.scenario_loader import load_scenario
    from consensus_sim.batch import simulate
    result = simulate(load_scenario('case_c_5pct'), 'backtracking', steps=300)
    print(json.dumps({'imported': imported, 'steps': result.steps,
                      'ros': sorted(m for m in sys.modules if m.split('.')[0] in BLOCKED)}))
""")


def test_core_imports_and_simulates_without_ros():
    proc = subprocess.run([sys.executable, '-c', SCRIPT], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report['ros'] == []
    assert report['steps'] == 300
    for module in ('consensus_agent.behaviours', 'consensus_agent.avoidance',
                   'consensus_agent.model', 'consensus_agent.consensus',
                   'consensus_agent.geometry', 'consensus_agent.group',
                   'consensus_agent.scenario_loader',
                   'consensus_sim.batch', 'consensus_sim.world', 'consensus_sim.cli'):
        assert module in report['imported']
