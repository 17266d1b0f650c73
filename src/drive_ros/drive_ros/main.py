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
    return run_nodes([make_node], args=args, executor=executor)


def run_nodes(makers, args=None, executor: str = "events") -> int:
    """Create the nodes ``maker()`` for each of ``makers`` in this process and spin them in one
    executor until a signal, every node ``done``, or a master node (the plant, which owns the
    run's time) ``done``; then drain, shut each down cleanly and exit.

    One maker is a node process; several are a *container* (drive_rig.container): the nodes
    share one DDS participant, so Fast DDS hands samples between them in-process.
    """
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
    nodes = []
    code = 0
    try:
        try:
            for make_node in makers:
                nodes.append(make_node())
        except RigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if executor == "events":
            from rclpy.experimental import EventsExecutor
            ex = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor
            ex = SingleThreadedExecutor()
        for node in nodes:
            ex.add_node(node)
        profile_dir = os.environ.get("RIG_PROFILE_DIR")   # developer aid: cProfile per process
        prof = None
        if profile_dir:
            import cProfile

            prof = cProfile.Profile()
            prof.enable()
        # the hot loop: one event per spin_once, so keep the checks around it cheap (the
        # context is shut down only by this function, so rclpy.ok() need not be asked)
        masters = [n for n in nodes if getattr(n, "master", False)]
        if len(masters) == 1:
            # the usual case (the plant, alone or in a container): _finished is its `done`
            master = masters[0]
            while not stop["flag"]:
                ex.spin_once(timeout_sec=0.05)
                if master.done:
                    break
        else:
            while not stop["flag"]:
                ex.spin_once(timeout_sec=0.05)
                if _finished(nodes, masters):
                    break
        if prof is not None:
            prof.disable()
            prof.dump_stats(os.path.join(profile_dir, f"{'+'.join(n.get_name() for n in nodes)}.prof"))
        drain(nodes, ex)
        from rclpy.duration import Duration

        for node in nodes:
            if hasattr(node, "on_shutdown"):
                node.on_shutdown()
        for node in nodes:
            if hasattr(node, "publish_diagnostics"):
                node.publish_diagnostics(final=True)
                node.diag_pub.wait_for_all_acked(Duration(seconds=2.0))
        end = time.monotonic() + LINGER_S
        while time.monotonic() < end and rclpy.ok():
            ex.spin_once(timeout_sec=0.02)
        for node in nodes:
            ex.remove_node(node)
    except RigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    return code


def _finished(nodes, masters) -> bool:
    """Every node is done, or one of the ``masters`` among them is (the run's clock has
    stopped): the end of :func:`run_nodes`' loop."""
    return any(n.done for n in masters) or all(getattr(n, "done", False) for n in nodes)


def drain(nodes, ex, idle_s: float = 0.5, limit_s: float = 20.0) -> None:
    """Before going, process what has already arrived (a replay leaves a backlog).

    Spins until nothing is waiting in any node's inbox and no node's period counter ``k``
    has moved for ``idle_s`` (a starved process may pause longer than that with work left,
    hence the inbox test), or ``limit_s`` at most.
    """
    nodes = [n for n in (nodes if isinstance(nodes, (list, tuple)) else [nodes]) if hasattr(n, "k")]
    if not nodes:
        return
    end = time.monotonic() + limit_s
    last, since = [n.k for n in nodes], time.monotonic()
    while time.monotonic() < end and rclpy.ok():
        ex.spin_once(timeout_sec=0.02)
        now_k = [n.k for n in nodes]
        if now_k != last:
            last, since = now_k, time.monotonic()
        elif time.monotonic() - since > idle_s and not any(n.pending() for n in nodes):
            break


def node_shell(stage_cls):
    """The node class that hosts ``stage_cls``: its ``NODE_SHELL`` ("module:Class"), else
    :class:`drive_ros.node.StageNode`."""
    import importlib

    from .node import StageNode

    path = getattr(stage_cls, "NODE_SHELL", None)
    if not path:
        return StageNode
    mod, _, name = path.partition(":")
    return getattr(importlib.import_module(mod), name)


def stage_main(stage_cls, node_cls=None, args=None) -> None:
    """``main`` for a node hosting ``stage_cls`` (``node_cls`` defaults to its node shell)."""
    cls = node_cls or node_shell(stage_cls)
    sys.exit(run(lambda: cls(stage_cls), args=args))
