"""``python -m hydroexo_control.echo TOPIC [--type pkg/msg/Name] [--count N] [--timeout S] [--once]``.

A small ``ros2 topic echo`` (ros2cli is not on PyPI): finds the topic's type in the ROS graph
(waiting up to ``--timeout`` s for it to appear), subscribes with the project's QoS (reliable,
volatile, keep last 10; best effort only if every publisher of the topic is best effort, which a
reliable reader would not match) and prints each message as YAML, built from the message's own
``get_fields_and_field_types()``: nested messages indented, arrays of numbers, booleans and strings
inline (``[a, b, c]``, floats as ``repr``, with ``.0`` added to a bare exponent mantissa,
``1e-05`` -> ``1.0e-05``, so YAML 1.1 readers also see a float; NaN/inf as ``.nan``/``.inf``),
arrays of messages as YAML block lists, ``byte``/``char`` values as integers, each message
followed by ``---``.

Exit codes: 0 after ``--count`` messages or on Ctrl-C / SIGTERM (no traceback); 1 if the topic does
not appear within ``--timeout``, has several types, or its type cannot be imported; 2 for bad
arguments. The output of one message parses with ``yaml.safe_load``.
"""
from __future__ import annotations

import argparse
import array
import importlib
import math
import os
import signal
import sys
import time

__all__ = ["format_message", "import_message_type", "wait_for_topic_type", "main"]

_YAML_WORDS = {"~", "null", "true", "false", "yes", "no", "on", "off", "y", "n", ".nan", ".inf", "-.inf"}
_SPECIAL_FIRST = set("-?:,[]{}#&*!|>'\"%@`+.0123456789")  # indicators, and anything number/date-like
_FLOW = set(",[]{}'\"")


def _yaml_str(s: str) -> str:
    """A YAML scalar for ``s``: plain when unambiguous, quoted otherwise (also valid in flow lists)."""
    plain = (s != "" and s == s.strip() and s[0] not in _SPECIAL_FIRST and not (set(s) & _FLOW)
             and ": " not in s and " #" not in s and not s.endswith(":") and s.isprintable()
             and s.lower() not in _YAML_WORDS)
    if plain:
        return s
    if s.isprintable():
        return "'" + s.replace("'", "''") + "'"
    return '"' + s.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'


def _is_message(v) -> bool:
    return hasattr(v, "get_fields_and_field_types")


def _scalar(v, ftype: str = "") -> str:
    if isinstance(v, bool) or type(v).__name__ == "bool_":
        return "true" if v else "false"
    if isinstance(v, (bytes, bytearray)):  # byte / octet scalar (bytes of length 1) or char
        return str(v[0]) if len(v) == 1 else "[" + ", ".join(str(b) for b in v) + "]"
    if isinstance(v, str):
        return _yaml_str(v)
    if isinstance(v, int) or type(v).__name__.startswith(("int", "uint")):
        return str(int(v))
    if isinstance(v, float) or type(v).__name__.startswith("float"):
        x = float(v)
        if math.isnan(x):
            return ".nan"
        if math.isinf(x):
            return ".inf" if x > 0 else "-.inf"
        r = repr(x)
        if "e" in r and "." not in r:  # 1e-05 -> 1.0e-05: same float, and a float for YAML 1.1 too
            r = r.replace("e", ".0e", 1)
        return r
    return _yaml_str(str(v))


def _is_sequence(v) -> bool:
    if isinstance(v, (list, tuple, array.array)):
        return True
    return type(v).__name__ == "ndarray"


def format_message(msg, indent: int = 0) -> str:
    """YAML text of a ROS 2 message (rclpy class), fields in declaration order.

    Parameters
    ----------
    msg : object
        An instance of a generated rclpy message class.
    indent : int
        Spaces before every line (nested messages use ``indent + 2``).

    Returns
    -------
    str
        Lines joined by newlines, without a trailing ``---``.
    """
    pad = " " * indent
    lines = []
    for name, ftype in msg.get_fields_and_field_types().items():
        v = getattr(msg, name)
        if _is_message(v):
            lines.append(f"{pad}{name}:")
            lines.append(format_message(v, indent + 2))
        elif isinstance(v, (bytes, bytearray)) and ("sequence<" in ftype or "[" in ftype):
            lines.append(f"{pad}{name}: [" + ", ".join(str(b) for b in v) + "]")
        elif _is_sequence(v):
            items = list(v)
            if items and _is_message(items[0]):
                lines.append(f"{pad}{name}:")
                for item in items:
                    body = format_message(item, indent + 2).split("\n")
                    body[0] = f"{pad}- " + body[0][indent + 2:]
                    lines.extend(body)
            else:
                lines.append(f"{pad}{name}: [" + ", ".join(_scalar(x) for x in items) + "]")
        else:
            lines.append(f"{pad}{name}: {_scalar(v, ftype)}")
    if not lines:  # a message without fields (e.g. std_msgs/Empty)
        lines.append(f"{pad}{{}}")
    return "\n".join(lines)


def import_message_type(type_name: str):
    """The rclpy message class of ``'pkg/msg/Name'`` (or ``'pkg/Name'``).

    Raises
    ------
    ValueError
        If the name is malformed.
    ImportError
        If the package or the class cannot be imported.
    """
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"message type must look like 'pkg/msg/Name', got {type_name!r}")
    pkg, _, cls = parts
    module = importlib.import_module(f"{pkg}.msg")
    try:
        return getattr(module, cls)
    except AttributeError:
        raise ImportError(f"{pkg}.msg has no message {cls!r}") from None


def wait_for_topic_type(node, topic: str, timeout: float) -> list[str]:
    """Types of ``topic`` in the ROS graph, polling every 50 ms for up to ``timeout`` s.

    Returns
    -------
    list[str]
        The advertised types (``'pkg/msg/Name'``), empty if the topic did not appear in time.
    """
    deadline = time.monotonic() + timeout
    while True:
        types = dict(node.get_topic_names_and_types()).get(topic, [])
        if types or time.monotonic() >= deadline:
            return list(types)
        time.sleep(0.05)


def _resolve(node, topic: str) -> str:
    try:
        return node.resolve_topic_name(topic)
    except Exception:  # noqa: BLE001 - older rclpy: plain absolute name
        return topic if topic.startswith("/") else "/" + topic


def _sigterm(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    """Entry point; returns the exit code (see module docstring)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:  # Ctrl-C before rclpy was up (while importing)
        return 0


def _main(argv) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import remove_ros_args

    full = list(sys.argv if argv is None else ["echo", *argv])
    parser = argparse.ArgumentParser(prog="python -m hydroexo_control.echo",
                                     description="Print the messages of a topic as YAML, like ros2 topic echo.")
    parser.add_argument("topic", help="topic name, e.g. /hydroexo/valve_command")
    parser.add_argument("--type", dest="msg_type", default=None,
                        help="message type pkg/msg/Name (default: taken from the ROS graph)")
    parser.add_argument("--count", type=int, default=0, help="exit after N messages (default: run until Ctrl-C)")
    parser.add_argument("--once", action="store_true", help="same as --count 1")
    parser.add_argument("--timeout", type=float, default=5.0,
                        help="s to wait for the topic to appear in the graph (default 5)")
    args = parser.parse_args(remove_ros_args(full)[1:])
    if args.count < 0:
        parser.error(f"--count must be >= 0, got {args.count}")
    if not (args.timeout >= 0 and math.isfinite(args.timeout)):
        parser.error(f"--timeout must be a finite number of seconds >= 0, got {args.timeout}")
    count = 1 if args.once else args.count
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        validate_full_topic_name(args.topic if args.topic.startswith(("/", "~")) else "/" + args.topic)
    except Exception as exc:  # noqa: BLE001 - rclpy raises its own InvalidTopicNameException
        parser.error(f"{args.topic!r} is not a valid topic name: {getattr(exc, 'error_msg', exc)}")

    signal.signal(signal.SIGTERM, _sigterm)
    rclpy.init(args=full)
    node = executor = None
    try:
        node = rclpy.create_node("hydroexo_echo", start_parameter_services=False)
        topic = _resolve(node, args.topic)
        msg_type = args.msg_type
        if msg_type is None:
            types = wait_for_topic_type(node, topic, args.timeout)
            if not types:
                print(f"error: topic {topic} did not appear in the ROS graph within {args.timeout:g} s "
                      f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}); give --type to subscribe anyway",
                      file=sys.stderr)
                return 1
            if len(types) > 1:
                print(f"error: topic {topic} has several types {types}; choose one with --type", file=sys.stderr)
                return 1
            msg_type = types[0]
        try:
            cls = import_message_type(msg_type)
        except (ImportError, ValueError) as exc:
            print(f"error: cannot import message type {msg_type!r} of {topic}: {exc}", file=sys.stderr)
            return 1

        received = [0]

        def on_message(msg) -> None:
            sys.stdout.write(format_message(msg) + "\n---\n")
            sys.stdout.flush()
            received[0] += 1

        reliability = ReliabilityPolicy.RELIABLE
        pubs = node.get_publishers_info_by_topic(topic)
        if pubs and all(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in pubs):
            reliability = ReliabilityPolicy.BEST_EFFORT  # a reliable reader would match none of them
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=reliability,
                         durability=DurabilityPolicy.VOLATILE)
        node.create_subscription(cls, topic, on_message, qos)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and (count == 0 or received[0] < count):
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:
                if rclpy.ok():
                    raise
                return 0  # Ctrl-C shut the context down while spinning: rclpy may raise other than ExternalShutdown
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except BrokenPipeError:  # e.g. piped into `head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
