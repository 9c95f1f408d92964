"""
The fleet: several agent nodes in one process and one executor.

``ros2 run consensus_agent fleet [--ids 1,2,3] [--executor events|single] --ros-args ...``

Each agent is an :class:`consensus_agent.ros.agent_node.AgentNode` in
``/robot<id>``, exactly as with one process per robot; the other ROS
arguments apply to all of them.  Many nodes in one process cost far less CPU
than a process each (see ``docs/speed.md``).  Ids come from ``--ids``, else
the parameter ``ids`` of a node named ``fleet``, else every robot of the
scenario.
"""

import argparse
import sys
from typing import List

from consensus_agent import compiled
from consensus_agent.parameters import DEFAULT_SCENARIO, EXECUTORS
from consensus_agent.ros.agent_node import AgentNode, stop_agents
from consensus_agent.ros.executors import run_nodes_main
from consensus_agent.ros.topics import robot_namespace
from consensus_agent.scenario_loader import load_scenario, ScenarioError
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args


def parse_fleet_ids(text: str) -> List[int]:
    """Return the ids of ``--ids`` (e.g. ``1,2,3``); ValueError when they are not distinct ids."""
    try:
        ids = [int(part) for part in text.replace(' ', '').split(',') if part]
    except ValueError:
        raise ValueError('--ids: expected ids like 1,2,3, got %r' % text) from None
    if not ids or any(i < 1 for i in ids) or len(set(ids)) != len(ids):
        raise ValueError('--ids: expected distinct ids >= 1, got %r' % text)
    return ids


def main(args=None) -> int:
    """Run several agent nodes in one process (``ros2 run consensus_agent fleet``)."""
    compiled.set_auto(False)    # robots' agents: numpy unless CONSENSUS_KERNELS=numba
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog='fleet', description='Host several consensus agents in one process.')
    parser.add_argument('--ids', help='robot ids, e.g. 1,2,3 (default: all of the scenario)')
    parser.add_argument('--executor', choices=EXECUTORS, default=None,
                        help='executor (default: the parameter executor, else events)')
    options = parser.parse_args(remove_ros_args(argv)[1:])

    def make_nodes(context, probe):
        _, probed = probe('fleet', {'ids': [0], 'scenario': DEFAULT_SCENARIO,
                                    'executor': 'events'})
        try:
            if options.ids:
                ids = parse_fleet_ids(options.ids)
            elif probed['ids'] != [0] and isinstance(probed['ids'], list):
                ids = parse_fleet_ids(','.join(str(i) for i in probed['ids']))
            else:
                ids = [r.id for r in load_scenario(probed['scenario']).robots]
        except ScenarioError as exc:
            raise ValueError(str(exc)) from None
        nodes = []
        for i in ids:
            nodes.append(AgentNode(namespace=robot_namespace(i), context=context,
                                   parameter_overrides=[
                                       Parameter('id', Parameter.Type.INTEGER, i)]))
        nodes[0].get_logger().info('fleet: agents %s in one process, %s executor'
                                   % (ids, options.executor or nodes[0].executor_kind))
        return nodes

    return run_nodes_main('fleet', argv, make_nodes, stop=stop_agents,
                          executor_kind=options.executor)


__all__ = ['main', 'parse_fleet_ids']


if __name__ == '__main__':
    sys.exit(main())
