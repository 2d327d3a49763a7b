"""The process side of a node: init, spin until the node says it is finished, clean exit.

Ctrl-C and SIGTERM (rclpy's signal handlers) end the spin; the node's ``close()`` then runs
before the executor is shut down (EventsExecutor must be shut down before destroying nodes).
"""
from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from ..config import ConfigError

__all__ = ["run_node"]


def run_node(factory, name: str, args=None) -> int:
    """Create the node with ``factory()``, spin it, return its exit code (2: bad parameters)."""
    rclpy.init(args=args)
    try:
        node = factory()
    except (ConfigError, ValueError) as exc:
        print(f"[{name}] error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        t_end = time.monotonic() + getattr(node, "linger_s", 0.3)
        while rclpy.ok() and time.monotonic() < t_end:  # let the last messages leave
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            node.close()
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    return int(node.exit_code)
