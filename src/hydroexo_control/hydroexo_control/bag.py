"""Inspect hydroexo bags: ``python -m hydroexo_control.bag info DIR`` and ``... plot DIR [--out F.png]``.

``info`` prints, per topic, the type, the message count, the first and last bag timestamp and the
mean rate, and the bag's duration. ``plot`` draws four stacked panels against time from the first
message: interaction wrench (``/hydroexo/wrench``), joint tracking error
(``/hydroexo/controller_state``), chamber pressures (``/hydroexo/actuator_state``) and valve
commands (``/hydroexo/valve_command``); a panel whose topic is absent is skipped with a note.

Both commands first :func:`~hydroexo_control.recording.recover` a bag left unclosed by a crash and
say so. Errors (missing directory, not a bag, bag still being recorded) are one line on stderr with
exit code 2.

The same reading is available as functions: :func:`read_bag`, :func:`bag_info`, :func:`plot_bag`.
Messages are decoded with rosbags (``deserialize_cdr``) using the ROS 2 Jazzy standard types plus
the definitions stored in the bag itself, so a bag recorded with an older ``hydroexo_msgs``
still decodes as it was written.
"""
from __future__ import annotations

import argparse
import contextlib
import sys
from datetime import UTC, datetime
from pathlib import Path

from .recording import BagError, UnclosedBagError, hydroexo_msg_dir, needs_recovery, recover

__all__ = ["read_bag", "bag_info", "format_info", "plot_bag", "main", "PLOT_TOPICS"]

PLOT_TOPICS = {
    "wrench": "/hydroexo/wrench",
    "tracking": "/hydroexo/controller_state",
    "pressure": "/hydroexo/actuator_state",
    "valve": "/hydroexo/valve_command",
}
_JOINTS = ("ankle", "knee", "hip")


def _check_closed(path: Path) -> Path:
    path = Path(path)
    if needs_recovery(path):  # raises NotABagError / BagBusyError
        raise UnclosedBagError(f"{path} was not closed cleanly (recorder killed?); "
                               f"run hydroexo_control.recording.recover({str(path)!r}) first")
    return path


@contextlib.contextmanager
def _rosbags_errors(path: Path):
    """Re-raise rosbags' reader/serde/type errors as :class:`BagError` naming the bag."""
    from rosbags.rosbag2 import ReaderError
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    try:
        yield
    except (ReaderError, SerdeError, TypesysError) as exc:
        raise BagError(f"{path}: {exc}") from exc


def _typestore_for(connections):
    """Jazzy standard types plus every definition stored in the bag (hydroexo .msg files if absent).

    Cached per set of (type, definition) pairs: a monitor re-reading bags does not rebuild it.
    """
    key = tuple(sorted({(c.topic, c.msgtype, c.msgdef.format.name, c.msgdef.data) for c in connections}))
    return _typestore_cached(key, tuple(connections))


_TYPESTORES: dict = {}


def _typestore_cached(key, connections):
    if key not in _TYPESTORES:
        if len(_TYPESTORES) > 16:
            _TYPESTORES.clear()
        _TYPESTORES[key] = _build_typestore(connections)
    return _TYPESTORES[key]


def _build_typestore(connections):
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import get_types_from_msg, get_typestore

    from .recording import _store_enum

    ts = get_typestore(_store_enum())
    for c in connections:
        if c.msgtype in ts.fielddefs:
            continue
        if c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data:
            ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        elif c.msgtype.startswith("hydroexo_msgs/"):
            f = hydroexo_msg_dir() / f"{c.msgtype.rsplit('/', 1)[1]}.msg"
            if not f.is_file():
                raise BagError(f"type {c.msgtype} of {c.topic} has no definition in the bag nor {f}")
            ts.register(get_types_from_msg(f.read_text(encoding="utf8"), c.msgtype))
        else:
            raise BagError(f"type {c.msgtype} of {c.topic} has no definition in the bag and is not a "
                           "Jazzy standard type")
    return ts


def _decode(ts, raw, msgtype: str):
    """``ts.deserialize_cdr`` that tolerates trailing bytes after the CDR content.

    rclpy (Fast CDR) sizes a message with an empty float64 sequence 4 bytes too long per such
    sequence (measured: an empty ``JointState`` is 44 bytes, its content 36), and rosbags
    rejects that with "CDR message size mismatch"; ROS 2 readers ignore the extra bytes. The
    content is decoded exactly as rosbags would, only the trailing-size check is skipped.
    """
    from rosbags.serde import SerdeError

    try:
        return ts.deserialize_cdr(raw, msgtype)
    except SerdeError as exc:
        if "size mismatch" not in str(exc) or bytes(raw[:2]) not in (b"\x00\x00", b"\x00\x01"):
            raise
    msgdef = ts.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    return func(memoryview(raw)[4:], 0, msgdef.cls, ts)[0]


def read_bag(path: Path, topics=None) -> dict[str, list[tuple[int, object]]]:
    """Every message of a closed bag, decoded, grouped by topic in bag-time order.

    Parameters
    ----------
    path : pathlib.Path
        Bag directory.
    topics : iterable of str, optional
        Only these topics (default: all). Each must be in the bag.

    Returns
    -------
    dict[str, list[tuple[int, object]]]
        topic -> [(t_ns, msg)]: bag timestamp in ns and the rosbags message object (fields as
        in the .msg, arrays as numpy arrays). Topics without messages map to ``[]``.

    Raises
    ------
    NotABagError, UnclosedBagError, BagBusyError
        See :mod:`hydroexo_control.recording`; an unclosed bag must be recovered first.
    KeyError
        If a requested topic is not in the bag.
    """
    from rosbags.rosbag2 import Reader

    path = _check_closed(path)
    with _rosbags_errors(path), Reader(path) as reader:
        conns = reader.connections
        if topics is not None:
            topics = list(topics)
            have = {c.topic for c in conns}
            missing = [t for t in topics if t not in have]
            if missing:
                raise KeyError(f"{path} has no topic {missing}; it has {sorted(have)}")
            conns = [c for c in conns if c.topic in topics]
        ts = _typestore_for(conns)
        out: dict[str, list[tuple[int, object]]] = {c.topic: [] for c in conns}
        for conn, t_ns, raw in reader.messages(connections=conns):
            out[conn.topic].append((t_ns, _decode(ts, raw, conn.msgtype)))
    return out


def bag_info(path: Path) -> dict:
    """Summary of a closed bag.

    Returns
    -------
    dict
        ``path``, ``storage`` ('mcap'), ``files`` (names), ``message_count``, ``start_ns`` and
        ``end_ns`` (ns, first/last bag timestamp, None if empty), ``duration_s`` (s, last minus
        first), ``recovered`` (True if :func:`recover` rebuilt it), and ``topics``: topic ->
        {``type``, ``count``, ``first_ns``, ``last_ns`` (ns or None), ``rate_hz`` (Hz, mean
        (count-1)/(last-first), None if fewer than 2 messages or no time span)}.

    Raises
    ------
    NotABagError, UnclosedBagError, BagBusyError
        As :func:`read_bag`.
    """
    from rosbags.rosbag2 import Reader

    path = _check_closed(path)
    with _rosbags_errors(path), Reader(path) as reader:
        topics = {c.topic: {"type": c.msgtype, "count": 0, "first_ns": None, "last_ns": None, "rate_hz": None}
                  for c in reader.connections}
        for conn, t_ns, _ in reader.messages():
            d = topics[conn.topic]
            d["count"] += 1
            d["first_ns"] = t_ns if d["first_ns"] is None else min(d["first_ns"], t_ns)
            d["last_ns"] = t_ns if d["last_ns"] is None else max(d["last_ns"], t_ns)
    import yaml

    meta = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf8"))["rosbag2_bagfile_information"]
    custom = meta.get("custom_data") or {}
    files = [Path(f).name for f in meta.get("relative_file_paths", [])]
    for d in topics.values():
        if d["count"] >= 2 and d["last_ns"] > d["first_ns"]:
            d["rate_hz"] = (d["count"] - 1) / ((d["last_ns"] - d["first_ns"]) * 1e-9)
    firsts = [d["first_ns"] for d in topics.values() if d["first_ns"] is not None]
    lasts = [d["last_ns"] for d in topics.values() if d["last_ns"] is not None]
    start, end = (min(firsts), max(lasts)) if firsts else (None, None)
    return {
        "path": str(path),
        "storage": "mcap",
        "files": files,
        "message_count": sum(d["count"] for d in topics.values()),
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9 if firsts else 0.0,
        "recovered": custom.get("hydroexo.recovered") == "true",
        "topics": topics,
    }


def _fmt_s(t_ns, start):
    return "-" if t_ns is None else f"{(t_ns - start) * 1e-9:.3f}"


def format_info(info: dict) -> str:
    """Human-readable table of :func:`bag_info`'s result (times in s from the bag start)."""
    start = info["start_ns"] or 0
    if info["start_ns"] is None:
        when = "empty"
    elif start > 10**18 // 2:  # ns since the epoch (wall clock), not sim time
        when = datetime.fromtimestamp(start * 1e-9, tz=UTC).isoformat(timespec="milliseconds")
    else:
        when = f"{start * 1e-9:.6f} s"
    lines = [f"bag:      {info['path']}" + ("   (recovered after an unclean shutdown)" if info["recovered"] else ""),
             f"storage:  {info['storage']}, files: {', '.join(info['files']) or '-'}",
             f"messages: {info['message_count']}",
             f"start:    {when}",
             f"duration: {info['duration_s']:.3f} s",
             ""]
    w_topic = max([len("topic")] + [len(t) for t in info["topics"]])
    w_type = max([len("type")] + [len(d["type"]) for d in info["topics"].values()])
    lines.append(f"{'topic':<{w_topic}}  {'type':<{w_type}}  {'count':>8}  {'first [s]':>10}  "
                 f"{'last [s]':>10}  {'rate [Hz]':>10}")
    for topic, d in sorted(info["topics"].items()):
        rate = "-" if d["rate_hz"] is None else f"{d['rate_hz']:.1f}"
        lines.append(f"{topic:<{w_topic}}  {d['type']:<{w_type}}  {d['count']:>8}  "
                     f"{_fmt_s(d['first_ns'], start):>10}  {_fmt_s(d['last_ns'], start):>10}  {rate:>10}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------
# plot
# ------------------------------------------------------------------------------------------

def _stamp_s(msg) -> float:
    s = msg.header.stamp
    return s.sec + s.nanosec * 1e-9


def _names(msg) -> list[str]:
    n = list(getattr(msg, "name", []) or [])
    return n if len(n) == 3 else list(_JOINTS)


def _stack(t, msgs, get):
    """(times, (n, 3) array) of the samples whose field ``get(msg)`` has exactly 3 values."""
    import numpy as np

    rows = [(ti, np.asarray(get(m), dtype=float)) for ti, m in zip(t, msgs)]
    rows = [(ti, r) for ti, r in rows if r.shape == (3,)]
    if not rows:
        return np.zeros(0), np.zeros((0, 3))
    return np.array([ti for ti, _ in rows]), np.array([r for _, r in rows])


def _panel_wrench(ax, t, msgs):
    t, f = _stack(t, msgs, lambda m: [m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z])
    ax.plot(t, f[:, 0], lw=1, label="F_x [N]")
    ax.plot(t, f[:, 1], lw=1, label="F_y [N]")
    ax.set_ylabel("force [N]")
    ax2 = ax.twinx()
    ax2.plot(t, f[:, 2], lw=1, color="tab:red", label="τ_z [N m]")
    ax2.set_ylabel("torque τ_z [N m]")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8)
    ax.set_title("interaction wrench at the back plate (/hydroexo/wrench)", fontsize=9)


def _panel_tracking(ax, t, msgs):
    t, e = _stack(t, msgs, lambda m: m.tracking_error)
    for j, name in enumerate(_JOINTS):
        ax.plot(t, e[:, j], lw=1, label=name)
    ax.set_ylabel("tracking error [rad]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("joint tracking error q − q̂_m (/hydroexo/controller_state)", fontsize=9)


def _panel_pressure(ax, t, msgs):
    names = _names(msgs[0])
    t1, p1 = _stack(t, msgs, lambda m: m.p1)
    t2, p2 = _stack(t, msgs, lambda m: m.p2)
    p1, p2 = p1 * 1e-6, p2 * 1e-6  # Pa -> MPa
    for j, name in enumerate(names):
        line, = ax.plot(t1, p1[:, j], lw=1, label=f"p1 {name}")
        ax.plot(t2, p2[:, j], lw=1, ls="--", color=line.get_color(), label=f"p2 {name}")
    ax.set_ylabel("pressure [MPa]")
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.set_title("chamber pressures, p1 solid, p2 dashed (/hydroexo/actuator_state)", fontsize=9)


def _panel_valve(ax, t, msgs):
    names = _names(msgs[0])
    t, u = _stack(t, msgs, lambda m: m.u)
    for j, name in enumerate(names):
        ax.plot(t, u[:, j], lw=1, label=name)
    ax.set_ylabel("valve command u [V]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("servo-valve commands (/hydroexo/valve_command)", fontsize=9)


_PANELS = (("wrench", _panel_wrench), ("tracking", _panel_tracking), ("pressure", _panel_pressure),
           ("valve", _panel_valve))


def plot_bag(path: Path, out: Path | None = None, time_base: str = "stamp") -> tuple[Path, list[str]]:
    """Draw the four standard panels of a closed bag into a PNG.

    Parameters
    ----------
    path : pathlib.Path
        Bag directory.
    out : pathlib.Path, optional
        PNG file to write (default: ``<path>.png`` next to the bag directory).
    time_base : {'stamp', 'record'}
        'stamp': time from ``header.stamp`` (the measurement time; falls back to 'record' if
        the plotted messages carry no stamps); 'record': the bag timestamp.

    Returns
    -------
    tuple[pathlib.Path, list[str]]
        The PNG written and the notes (skipped panels, time base fallback).

    Raises
    ------
    BagError
        If the bag holds none of :data:`PLOT_TOPICS` with messages; as :func:`read_bag` otherwise.
    ValueError
        If ``time_base`` is not 'stamp' or 'record'.
    """
    if time_base not in ("stamp", "record"):
        raise ValueError(f"time_base must be 'stamp' or 'record', got {time_base!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    path = Path(path)
    out = Path(out) if out is not None else path.parent / f"{path.name}.png"
    data = read_bag(path)
    notes, panels = [], []
    for key, fn in _PANELS:
        topic = PLOT_TOPICS[key]
        if topic not in data:
            notes.append(f"{topic} not in the bag: '{key}' panel skipped")
        elif not data[topic]:
            notes.append(f"{topic} has no messages: '{key}' panel skipped")
        else:
            panels.append((key, fn, data[topic]))
    if not panels:
        raise BagError(f"{path} has none of the plotted topics with messages: {sorted(PLOT_TOPICS.values())}")
    if time_base == "stamp" and not all(any(_stamp_s(m) != 0.0 for _, m in msgs) for _, _, msgs in panels):
        notes.append("some plotted topics carry no header.stamp: using the bag timestamps instead")
        time_base = "record"
    times = [np.array([_stamp_s(m) if time_base == "stamp" else t * 1e-9 for t, m in msgs]) for _, _, msgs in panels]
    t0 = min(float(t.min()) for t in times)

    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 2.7 * len(panels) + 0.6), sharex=True, squeeze=False)
    for ax, (_key, fn, msgs), t in zip(axes[:, 0], panels, times):
        fn(ax, t - t0, [m for _, m in msgs])
        ax.grid(True, alpha=0.3)
    label = "header.stamp" if time_base == "stamp" else "bag time"
    axes[-1, 0].set_xlabel(f"t [s] from the first message ({label})")
    fig.suptitle(f"bag {path.name}", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out, notes


def plot_scene(path: Path, out: Path | None = None, frames: int = 6) -> Path:
    """Draw the bag's 3-D view (``/hydroexo/markers``) in the sagittal plane at ``frames``
    instants spread over the run, overlaid and coloured by time: the leg, the cylinders, the back
    plate, the interaction-force arrow and, when recorded, the human's and the desired pose.

    Returns the PNG written (default ``<path>-scene.png``). Raises :class:`BagError` if the bag
    has no markers (recorded with ``marker_rate_hz: 0``, or before the view existed).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    path = Path(path)
    out = Path(out) if out is not None else path.parent / f"{path.name}-scene.png"
    if not bag_info(path)["topics"].get("/hydroexo/markers", {}).get("count"):
        raise BagError(f"{path} has no /hydroexo/markers (recorded without the 3-D view?)")
    msgs = read_bag(path, topics=["/hydroexo/markers"])["/hydroexo/markers"]
    picks = [msgs[i][1] for i in np.unique(np.linspace(0, len(msgs) - 1, frames).round().astype(int))]
    fig, ax = plt.subplots(figsize=(6.5, 7))
    cmap = plt.get_cmap("viridis")
    styles = {"leg": (4.0, None), "cylinders/barrel": (3.0, "#2659bf"), "cylinders/rod": (1.5, "#999999")}
    for k, m in enumerate(picks):
        c = cmap(k / max(1, len(picks) - 1))
        mk = {x.ns: x for x in m.markers}
        for ns, (width, colour) in styles.items():
            if ns not in mk:
                continue
            pts = np.array([[p.x, p.y] for p in mk[ns].points])
            segs = [pts] if ns == "leg" else [pts[i:i + 2] for i in range(0, len(pts), 2)]
            for seg in segs:
                ax.plot(seg[:, 0], seg[:, 1], color=colour or c, lw=width, alpha=0.9, solid_capstyle="round")
        for ns, colour in (("wrench/force", "#d11a1a"), ("human", "#1aa64d"), ("desired", "#f2bf1a")):
            if ns in mk and len(mk[ns].points) == 2:
                a, b = mk[ns].points
                ax.annotate("", xy=(b.x, b.y), xytext=(a.x, a.y),
                            arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.5, "alpha": 0.8})
        if "text" in mk:
            t = mk["text"].text.splitlines()[0]
            top = np.array([[p.x, p.y] for p in mk["leg"].points])[-1] if "leg" in mk else (0, 0)
            ax.text(top[0], top[1] + 0.03, t.replace("t = ", ""), color=c, fontsize=7, ha="center")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (forward)")
    ax.set_ylabel("y [m] (up)")
    ax.grid(True, alpha=0.3)
    name = path.parent.name if path.name == "bag" else path.name
    ax.set_title(f"{name}: the leg at {len(picks)} instants (red: F_hm, green: x_h, yellow: x_m)", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------

def _recover_if_needed(path: Path) -> None:
    if needs_recovery(path):
        rep = recover(path)
        print(f"note: {path} was not closed cleanly (recorder crashed?); recovered {rep.message_count} "
              f"messages in {rep.seconds:.2f} s, discarded a torn tail of {rep.dropped_bytes} bytes",
              file=sys.stderr)


def main(argv=None) -> int:
    """Entry point; returns the exit code (0 ok, 2 error)."""
    parser = argparse.ArgumentParser(prog="python -m hydroexo_control.bag", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_info = sub.add_parser("info", help="topics, counts, stamps, rates and duration of a bag")
    p_info.add_argument("dir", type=Path, help="bag directory")
    p_plot = sub.add_parser("plot", help="wrench, tracking error, pressures and valve commands vs time")
    p_plot.add_argument("dir", type=Path, help="bag directory")
    p_plot.add_argument("--out", type=Path, default=None, help="PNG to write (default: DIR.png)")
    p_plot.add_argument("--time", choices=("stamp", "record"), default="stamp",
                        help="time axis: header.stamp (default) or bag timestamp")
    p_scene = sub.add_parser("scene", help="the recorded 3-D view in the sagittal plane at a few instants")
    p_scene.add_argument("dir", type=Path, help="bag directory")
    p_scene.add_argument("--out", type=Path, default=None, help="PNG to write (default: DIR-scene.png)")
    p_scene.add_argument("--frames", type=int, default=6, help="instants drawn, spread over the run (default 6)")
    args = parser.parse_args(argv)
    try:
        _recover_if_needed(args.dir)
        if args.cmd == "info":
            print(format_info(bag_info(args.dir)))
        elif args.cmd == "scene":
            print(f"wrote {plot_scene(args.dir, args.out, args.frames)}")
        else:
            out, notes = plot_bag(args.dir, args.out, args.time)
            for n in notes:
                print(f"note: {n}", file=sys.stderr)
            print(f"wrote {out}")
    except (BagError, KeyError, OSError, ValueError) as exc:
        msg = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
        print(f"error: {' '.join(msg.split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
