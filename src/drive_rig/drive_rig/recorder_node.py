"""ROS node ``recorder``: writes every rig topic into a rosbag2 directory with MCAP storage.

Subscriptions are raw (the received CDR bytes are written as they are; rclpy's
``serialize_message`` is not byte-exact, ros-on-pypi.md), reliable with a deep history.
The log time of each message is its header stamp (the contract). The experiment's
description (``description_file``) is written as the description topic and as metadata.

Nothing is lost silently: the recorder counts what it wrote per topic and compares it
with what each publisher says it published (the ``published:<topic>`` values of the
nodes' ``/diagnostics``). On SIGINT/SIGTERM it drains until the counts agree (or
``drain_timeout``), writes the comparison into the bag's metadata, closes the bag and
prints the report; a bag closed this way is always readable.
"""

from __future__ import annotations

import signal
import struct
import sys
import time
from collections import defaultdict
from pathlib import Path

import rclpy
import yaml
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from drive_core.yamlio import safe_load as _yaml_load
from drive_core.errors import RigError
from drive_core.topics import TOPICS, ros_type, topic
from drive_ros.qos import qos_for

from .bagio import BagWriter
from .recording_report import completeness


DRAIN_QUIET_S = 0.25   # on stop: nothing delivered for this long means the queue is empty


def header_stamp_ns(raw: bytes) -> int:
    """Stamp [ns] of a CDR message that starts with a builtin_interfaces/Time (Header, Clock)."""
    little = raw[1] == 1
    sec, nsec = struct.unpack_from("<iI" if little else ">iI", raw, 4)
    return sec * 1_000_000_000 + nsec


class RecorderNode(Node):
    def __init__(self):
        super().__init__("recorder")
        self.declare_parameter("output", "")
        self.declare_parameter("description_file", "")
        self.declare_parameter("rig_namespace", "/rig")
        self.declare_parameter("topics", "")   # comma-separated keys; empty: every rig topic
        self.declare_parameter("drain_timeout", 5.0)
        # nodes whose final counts must arrive before the recording counts as complete
        self.declare_parameter("expected_nodes", "")
        out = self.get_parameter("output").value
        if not out:
            raise RigError("recorder.output: give the bag directory to write (-p output:=bags/NAME)")
        ns = self.get_parameter("rig_namespace").value
        desc_file = self.get_parameter("description_file").value
        description = {}
        if desc_file:
            try:
                description = _yaml_load(Path(desc_file).read_text()) or {}
            except OSError as exc:
                raise RigError(f"recorder.description_file: cannot read {desc_file}: {exc}") from None
        keys = [k.strip() for k in self.get_parameter("topics").value.split(",") if k.strip()] \
            or [k for k in TOPICS if k != "description"]
        self.drain_timeout = float(self.get_parameter("drain_timeout").value)
        self.expected_nodes = [n.strip() for n in self.get_parameter("expected_nodes").value.split(",")
                               if n.strip()]
        self.final_from: set[str] = set()
        self.writer = BagWriter(out, description=description, namespace=ns)
        self.written = defaultdict(int)
        self.published: dict[str, dict[str, int]] = {}   # node -> topic -> count
        self.subs = []
        for key in keys:
            t = topic(key)
            name = t.name(ns)
            self.subs.append(self.create_subscription(
                ros_type(t.msg_type), name,
                lambda raw, name=name, t=t: self._on_raw(name, t.msg_type, raw),
                qos_for(key), raw=True))
        self.out = out
        self.get_logger().info(f"recording {len(keys)} topics into {out}")

    def _on_raw(self, name: str, msg_type: str, raw: bytes) -> None:
        t_ns = header_stamp_ns(raw) if msg_type != "std_msgs/msg/String" else 0
        self.writer.write_raw(name, msg_type, t_ns, raw)
        self.written[name] += 1
        if msg_type == "diagnostic_msgs/msg/DiagnosticArray" and name == "/diagnostics":
            msg = deserialize_message(raw, ros_type(msg_type))
            for st in msg.status:
                counts = {kv.key[len("published:"):]: int(kv.value) for kv in st.values
                          if kv.key.startswith("published:")}
                if counts:
                    self.published[st.name] = counts
                if any(kv.key == "final" and kv.value == "true" for kv in st.values):
                    self.final_from.add(st.name)

    def published_totals(self) -> dict[str, int]:
        totals = defaultdict(int)
        for counts in self.published.values():
            for name, n in counts.items():
                totals[name] += n
        return dict(totals)

    def finish(self, executor) -> int:
        """Drain until written matches published, record the comparison, close the bag.

        Whatever the counts say, what the transport has already delivered is written: the
        drain goes on until nothing has arrived for ``DRAIN_QUIET_S`` (a publisher without
        ``/diagnostics`` counts, such as a replay that waited for its samples to be
        acknowledged and exited, has no count to wait for; its last samples may still be in
        this reader's queue when the signal comes).
        """
        now = time.monotonic()
        end = now + self.drain_timeout
        n_seen, quiet_from = sum(self.written.values()), now
        while now < end:
            ok, _ = completeness(self.published_totals(), dict(self.written),
                                 self.expected_nodes, self.final_from)
            n = sum(self.written.values())
            if n != n_seen:
                n_seen, quiet_from = n, now
            if ok and now - quiet_from >= DRAIN_QUIET_S:
                break
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
        ok, report = completeness(self.published_totals(), dict(self.written),
                                  self.expected_nodes, self.final_from)
        self.writer.set_custom_data("rig.recording", yaml.safe_dump(report, sort_keys=True))
        self.writer.close()
        print(format_report(self.out, ok, report), flush=True)
        return 0 if ok else 3


def format_report(path: str, ok: bool, report: dict) -> str:
    lines = [f"recorder: {'complete' if ok else 'INCOMPLETE'}: {path}"]
    if report.get("missing_final"):
        lines.append(f"  no final count from: {', '.join(report['missing_final'])} "
                     f"(what they published is unknown)")
    for name, row in sorted(report["topics"].items()):
        pub = row["published"] if row["published"] is not None else "?"
        lines.append(f"  {name:42s} published {pub!s:>8}  written {row['written']:>8}"
                     + (f"  LOST {row['lost']}" if row.get("lost") else ""))
    return "\n".join(lines)


def main(args=None):
    stop = {"flag": False}

    def _handler(signum, frame):
        stop["flag"] = True

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    node = None
    try:
        node = RecorderNode()
        from rclpy.experimental import EventsExecutor
        ex = EventsExecutor()
        ex.add_node(node)
        while not stop["flag"] and rclpy.ok():
            ex.spin_once(timeout_sec=0.05)
        code = node.finish(ex)
    except RigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            try:
                node.writer.close()
            except Exception:  # noqa: BLE001 - closing twice is harmless; never lose the bag
                pass
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    sys.exit(code)


if __name__ == "__main__":
    main()
