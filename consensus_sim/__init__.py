"""
Simulation of the consensus agents' world.

The arena with its walls, obstacles and no-communication zones, the simulated
laser, the headless batch simulator with its reports and figures, and the
rclpy simulator node that stands in for the robots' differential-drive bases.
"""
