"""Several hydroexo nodes in one process: ``python -m hydroexo_control.nodes.compose intent motion
--ros-args --params-file F``.

The rclpy counterpart of a ROS 2 component container. Every node keeps its name, parameters
(node-scoped entries of the params file apply as usual), topics and services; only the process is
shared. Putting the intent and motion nodes together keeps the intent → motion hop inside the
process, which on a small machine is what lets the graph keep 1 kHz (README, Performance).
"""
from __future__ import annotations

import importlib
import sys

#: short name -> (module, node class, node name); the one table of the graph's nodes (the launcher
#: builds its process layouts from it), in start order: the plant last, it waits for its subscribers
COMPONENTS = {
    "monitor": ("hydroexo_control.nodes.monitor_node", "MonitorNode", "hydroexo_monitor"),
    "motion": ("hydroexo_control.nodes.motion_node", "MotionNode", "hydroexo_motion"),
    "intent": ("hydroexo_control.nodes.intent_node", "IntentNode", "hydroexo_intent"),
    "plant": ("hydroexo_control.nodes.plant_node", "PlantNode", "hydroexo_plant"),
}
#: the control loop's critical path, in order: plant -> intent -> motion -> plant
LOOP = ("plant", "intent", "motion")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    names, ros_args = argv[:split], argv[split:]
    unknown = [n for n in names if n not in COMPONENTS]
    if not names or unknown:
        print(f"usage: python -m hydroexo_control.nodes.compose {{{','.join(COMPONENTS)}}}... --ros-args ...; "
              f"unknown: {unknown}", file=sys.stderr)
        return 2
    from ..ros.runtime import run_nodes  # here: the launcher imports this table without rclpy

    factories = []
    for n in names:
        module, cls, node_name = COMPONENTS[n]
        factories.append((getattr(importlib.import_module(module), cls), node_name))
    return run_nodes(factories, ["compose", *ros_args])


if __name__ == "__main__":
    sys.exit(main())
