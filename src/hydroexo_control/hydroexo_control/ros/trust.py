"""Who may publish what: the loop's inputs are checked against the graph (trust on the wire).

Anyone on a ROS 2 domain can publish on any topic, under any node name, and the Fast DDS of the
PyPI wheels has no DDS Security (README, "Trust model"). What a node can check is the graph: for
each of its inputs, the publishers' node names and their count. A topic of the control loop has
exactly one publisher, a known node (or, for an external driver's topics, one node of any name);
anything else — a second graph on the domain, a test tool, a forger — is a violation: the node
refuses to act on the topic (safe state) and the run is failed.
"""
from __future__ import annotations

import time
from typing import Any

from . import topics as T

__all__ = ["expected_publishers", "PublisherCheck"]

_UNKNOWN = "_NODE_NAME_UNKNOWN_"  # what the graph says of an endpoint whose node it does not know (yet)


def expected_publishers(p: dict[str, Any]) -> dict[str, str]:
    """Topic -> the node that may publish it, from the common parameters (``trusted_*``); an
    empty name means "one publisher of any name" (an external driver's topics)."""
    plant, intent, motion = p["trusted_plant"], p["trusted_intent"], p["trusted_motion"]
    return {T.JOINT_STATES: plant, T.ACTUATOR_STATE: plant, T.WRENCH: plant, T.MOTION_INTENT: intent,
            T.VALVE_COMMAND: motion, T.CONTROLLER_STATE: motion}


class PublisherCheck:
    """Checks, on demand, that each watched topic has exactly the one publisher it may have."""

    #: how long an endpoint may go without a node name: discovery announces the endpoint before its
    #: node's name arrives; a DDS writer that is no ROS node never gets one
    UNNAMED_GRACE_S = 2.0

    def __init__(self, node: Any, expected: dict[str, str]):
        self.node, self.expected = node, dict(expected)
        self.seen: list[str] = []  # every distinct violation found so far
        self._unnamed_since: dict[tuple, float] = {}  # endpoint gid -> when it was first seen without a name

    def _names(self, topic: str) -> list[str]:
        now = time.monotonic()
        names = []
        for info in self.node.get_publishers_info_by_topic(topic):
            name = info.node_name
            if name == _UNKNOWN:
                first = self._unnamed_since.setdefault(tuple(info.endpoint_gid), now)
                if now - first < self.UNNAMED_GRACE_S:
                    continue  # its name is still on its way
                name = "a publisher without a ROS node name"
            names.append(name)
        return sorted(names)

    def violations(self) -> list[str]:
        """What is wrong now (one line per topic); new ones are also appended to :attr:`seen`."""
        out = []
        for topic, who in self.expected.items():
            names = self._names(topic)
            if who and any(n != who for n in names):
                out.append(f"{topic} is published by {', '.join(n for n in names if n != who)} (only {who} may)")
            elif len(names) > 1:
                out.append(f"{topic} has {len(names)} publishers ({', '.join(names)}): another graph or tool on "
                           f"this ROS_DOMAIN_ID?")
        for v in out:
            if v not in self.seen:
                self.seen.append(v)
        return out
