"""Build script of the consensus_agent ament_python package."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'consensus_agent'
share_dir = os.path.join('share', package_name)


def _files(pattern):
    """Return the files matching ``pattern`` (relative to this file), sorted."""
    return sorted(path for path in glob(pattern) if os.path.isfile(path))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['consensus_agent', 'consensus_agent.*', 'consensus_sim',
                                    'consensus_sim.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        (share_dir, ['package.xml']),
        (os.path.join(share_dir, 'config'), _files('config/*.yaml')),
        (os.path.join(share_dir, 'scripts'), _files('scripts/*.sh')),
    ],
    python_requires='>=3.10',
    install_requires=['numpy', 'pyyaml', 'matplotlib'],
    extras_require={'test': ['pytest'],
                    # rosbag2 (MCAP) bags of runs, the recorder node, analysis of bags
                    'bag': ['rosbags>=0.11.9', 'mcap>=1.6', 'mcap-ros2-support>=0.6'],
                    # the live view in Foxglove (a WebSocket server)
                    'live': ['foxglove-sdk>=0.30.3'],
                    # consensus-batch study --scheduler: a Dask cluster, SLURM via dask-jobqueue
                    'cluster': ['dask[distributed]>=2024.1', 'dask-jobqueue>=0.8.5'],
                    # the compiled laser kernel, equal to the bit to numpy
                    'fast': ['numba>=0.60']},
    zip_safe=True,
    maintainer='consensus_agent maintainers',
    maintainer_email='maintainers@example.org',
    description=(
        'Consensus of multi-agent systems under communication loss: '
        'back-tracking and history-following agents for ROS 2.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'agent = consensus_agent.ros.agent_node:main',
            'sim = consensus_sim.ros.sim_node:main',
            'consensus-batch = consensus_sim.cli:main',
            'consensus-agent = consensus_agent.ros.agent_node:main',
            'consensus-sim = consensus_sim.ros.sim_node:main',
            'fleet = consensus_agent.ros.fleet:main',
            'consensus-fleet = consensus_agent.ros.fleet:main',
            'fleet_command = consensus_agent.ros.fleet_command:main',
            'consensus-fleet-command = consensus_agent.ros.fleet_command:main',
            'swarm = consensus_agent.ros.swarm_node:main',
            'consensus-swarm = consensus_agent.ros.swarm_node:main',
            'record = consensus_agent.ros.recorder:main',
            'consensus-record = consensus_agent.ros.recorder:main',
        ],
    },
)
