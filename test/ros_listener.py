"""A listener node for tests: records what arrives on some topics."""

import time

import rclpy
from rclpy.executors import SingleThreadedExecutor


class Listener:
    """A node in a test's context that records what arrives on some topics."""

    def __init__(self, context, topics):
        """Subscribe to ``topics``: (name, message type, QoS) triples."""
        self.node = rclpy.create_node('listener', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.messages = {topic: [] for topic, _, _ in topics}
        self.subs = [self.node.create_subscription(kind, topic, self.messages[topic].append,
                                                   qos)
                     for topic, kind, qos in topics]

    def wait_matched(self, *publishers, timeout=5.0):
        """Wait until both ends of every subscription (and ``publishers``) have matched."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(sub.get_publisher_count() > 0 for sub in self.subs) and \
                    all(pub.get_subscription_count() > 0 for pub in publishers):
                return
            self.executor.spin_once(timeout_sec=0.05)
        raise AssertionError('listener subscriptions never matched a publisher')

    def spin_until(self, predicate, timeout=5.0):
        """Spin until ``predicate()`` holds or ``timeout`` s pass; return it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def close(self):
        """Destroy the node and its executor."""
        self.executor.shutdown()
        self.node.destroy_node()
