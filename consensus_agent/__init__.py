"""
Consensus of multi-agent systems under communication loss.

The algorithm core (model, delayed consensus input, memoryless, back-tracking
and history-following behaviours, laser obstacle avoidance, scenarios) imports
nothing from ROS; :mod:`consensus_agent.agent_node` is the rclpy shell around it.
"""

__version__ = '0.1.0'
