"""ROS node ``replay``: republish a recorded bag on its own (simulation) time.

Publishes ``/clock`` and the chosen topics in stamp order, so estimator and protection
nodes can run against a recording. Flow control instead of a wall-clock pace by default:
the publishers are reliable with keep-all history, so a slow subscriber slows the replay
rather than losing samples; ``rate`` > 0 paces it to ``rate`` x the recorded time.
The raw CDR bytes of the bag are published as they are (no re-serialisation).
"""

from __future__ import annotations

import itertools
import sys
import time

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from drive_core.errors import RigError
from drive_core.topics import TOPICS, ros_type
from drive_ros.main import run

from .bagio import iter_raw, resolve_topics

STALL_S = 60.0   # a reader that takes nothing for this long is gone or stuck
REPLAY_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)

# what a replay republishes by default: the plant's measurements, the commands and the
# references, i.e. everything an estimator or the supervisor consumes
DEFAULT_KEYS = ("clock", "phase_currents", "phase_voltages", "shaft", "voltage_command",
                "load_torque_command", "speed_reference", "temperature_stator", "temperature_rotor")


class ReplayNode(Node):
    def __init__(self):
        super().__init__("replay")
        self.declare_parameter("bag", "")
        self.declare_parameter("topics", "")         # comma-separated keys; empty: DEFAULT_KEYS
        self.declare_parameter("rate", 0.0)          # 0: as fast as flow control allows
        self.declare_parameter("rig_namespace", "/rig")
        self.declare_parameter("min_subscribers", 1)  # wait for this many on each replayed topic
        self.declare_parameter("expected_subscribers", "")  # per topic 'key=n,...' (overrides the above)
        self.declare_parameter("match_timeout", 10.0)
        bag = self.get_parameter("bag").value
        if not bag:
            raise RigError("replay.bag: give the bag to replay (-p bag:=bags/NAME)")
        ns = self.get_parameter("rig_namespace").value
        keys = [k.strip() for k in self.get_parameter("topics").value.split(",") if k.strip()] \
            or list(DEFAULT_KEYS)
        names = {TOPICS[k].name(ns): TOPICS[k] for k in keys if k in TOPICS}
        unknown = [k for k in keys if k not in TOPICS]
        if unknown:
            raise RigError(f"replay.topics: unknown topic key(s) {', '.join(unknown)}")
        # the bag may come from elsewhere, under another namespace: read each topic under its
        # name in the bag, publish it under the rig's (where the nodes listen)
        in_bag = resolve_topics(bag, [t.key for t in names.values()])   # clear BagError if no bag
        self.messages = iter_raw(bag, [n for n in in_bag.values() if n])
        self.pubs = {n: self.create_publisher(ros_type(t.msg_type), n, REPLAY_QOS)
                     for n, t in names.items()}
        self.route = {in_bag[t.key]: self.pubs[n] for n, t in names.items() if in_bag[t.key]}
        self.rate = float(self.get_parameter("rate").value)
        self.min_subs = {n: int(self.get_parameter("min_subscribers").value) for n in names}
        for item in filter(None, (x.strip() for x in self.get_parameter("expected_subscribers").value.split(","))):
            key, _, count = item.partition("=")
            if key not in TOPICS or not count.strip().isdigit():
                raise RigError(f"replay.expected_subscribers: bad item {item!r}")
            self.min_subs[TOPICS[key].name(ns)] = int(count)
        self.match_deadline = time.monotonic() + float(self.get_parameter("match_timeout").value)
        self.count = 0
        self.pending = None
        self.full_retries = 0
        self.stalled_since = None   # wall time of the first refused publish of a stall
        self.done = False
        self.started = None
        self.first_t = None
        self.create_timer(0.02, self._tick)

    def on_shutdown(self, timeout_s: float = 30.0) -> None:
        """Stay until every subscriber acknowledged every replayed sample."""
        from rclpy.duration import Duration

        end = time.monotonic() + timeout_s
        for name, pub in self.pubs.items():
            if not pub.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic()))):
                self.get_logger().warn(f"{name}: not every replayed sample was acknowledged")

    def _matched(self) -> bool:
        # /clock may legitimately have no subscriber; every other replayed topic needs its readers
        return all(p.get_subscription_count() >= self.min_subs.get(n, 0) for n, p in self.pubs.items())

    def _pending_then(self, messages):
        """The message a full history refused (if any), then the rest of the bag.

        (``itertools.chain``, not a generator: a generator left suspended would close
        ``messages`` when it is collected.)
        """
        if self.pending is None:
            return messages
        item, self.pending = self.pending, None
        return itertools.chain([item], messages)

    def _tick(self) -> None:
        if self.done:
            return
        if self.started is None:
            if not self._matched() and time.monotonic() < self.match_deadline:
                return
            self.started = time.monotonic()
        budget_end = time.monotonic() + 0.05
        for name, t_ns, raw in self._pending_then(self.messages):
            if self.first_t is None:
                self.first_t = t_ns
            if self.rate > 0:
                due = self.started + (t_ns - self.first_t) * 1e-9 / self.rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(min(delay, 0.05))
            try:
                self.route[name].publish(raw)
            except _rclpy.RCLError as exc:
                # the keep-all history is full (a reader is behind; Fast DDS gives up after its
                # blocking time): keep the message, let the readers catch up, try again - for
                # STALL_S at most, and for that error only
                now = time.monotonic()
                self.stalled_since = self.stalled_since or now
                if "cannot publish" not in str(exc) or now - self.stalled_since > STALL_S:
                    raise RigError(f"replay: {name} could not be published for "
                                   f"{now - self.stalled_since:.0f} s ({str(exc).strip()[:200]}): "
                                   f"no reader takes the samples") from exc
                self.pending = (name, t_ns, raw)
                self.full_retries += 1
                return
            self.stalled_since = None
            self.count += 1
            if time.monotonic() > budget_end:
                return  # give the executor a turn
        self.get_logger().info(f"replay finished: {self.count} messages"
                               + (f" ({self.full_retries} wait(s) for slow readers)" if self.full_retries else ""))
        self.done = True


def main(args=None):
    sys.exit(run(ReplayNode, args=args))


if __name__ == "__main__":
    main()
