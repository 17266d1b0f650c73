"""The uniform ``main`` of every rig node: init, spin, clean shutdown, clear errors.

SIGINT and SIGTERM end the spin (rclpy's own handlers are off, so the node can still
publish its final diagnostics and flush before it goes); a :class:`RigError` at start-up
(an unknown or non-physical parameter) prints one line naming the problem and exits 2.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import rclpy
from rclpy.signals import SignalHandlerOptions

from drive_core.errors import RigError

LINGER_S = 0.3  # let reliable writers deliver the last samples before the node is destroyed


def run(make_node, args=None, executor: str = "events") -> int:
    """Create the node with ``make_node()`` and spin it until a signal or ``node.done``."""
    stop = {"flag": False}

    def _handler(signum, frame):
        stop["flag"] = True

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl's RCLError: an unparseable --ros-args value
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"error: bad --ros-args: {text}", file=sys.stderr)
        return 2
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        try:
            node = make_node()
        except RigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if executor == "events":
            from rclpy.experimental import EventsExecutor
            ex = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor
            ex = SingleThreadedExecutor()
        ex.add_node(node)
        profile_dir = os.environ.get("RIG_PROFILE_DIR")   # developer aid: cProfile per node
        prof = None
        if profile_dir:
            import cProfile

            prof = cProfile.Profile()
            prof.enable()
        while not stop["flag"] and not getattr(node, "done", False) and rclpy.ok():
            ex.spin_once(timeout_sec=0.05)
        if prof is not None:
            prof.disable()
            prof.dump_stats(os.path.join(profile_dir, f"{node.get_name()}.prof"))
        drain(node, ex)
        if hasattr(node, "on_shutdown"):
            node.on_shutdown()
        if hasattr(node, "publish_diagnostics"):
            node.publish_diagnostics(final=True)
            from rclpy.duration import Duration

            node.diag_pub.wait_for_all_acked(Duration(seconds=2.0))
        end = time.monotonic() + LINGER_S
        while time.monotonic() < end and rclpy.ok():
            ex.spin_once(timeout_sec=0.02)
        ex.remove_node(node)
    except RigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    return code


def drain(node, ex, idle_s: float = 0.5, limit_s: float = 20.0) -> None:
    """Before going, process what has already arrived (a replay leaves a backlog).

    Spins until nothing is waiting in the node's inbox and its period counter ``k`` has
    not moved for ``idle_s`` (a starved process may pause longer than that with work
    left, hence the inbox test), or ``limit_s`` at most.
    """
    if not hasattr(node, "k"):
        return
    end = time.monotonic() + limit_s
    last, since = node.k, time.monotonic()
    while time.monotonic() < end and rclpy.ok():
        ex.spin_once(timeout_sec=0.02)
        if node.k != last:
            last, since = node.k, time.monotonic()
        elif time.monotonic() - since > idle_s and not node.pending():
            break


def stage_main(stage_cls, node_cls=None, args=None) -> None:
    """``main`` for a node hosting ``stage_cls`` (``node_cls`` defaults to StageNode)."""
    from .node import StageNode

    cls = node_cls or StageNode
    sys.exit(run(lambda: cls(stage_cls), args=args))
