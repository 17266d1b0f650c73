"""ROS node ``container``: several rig nodes in one process, one executor (a component container).

``ros2 run drive_rig container NAME=PACKAGE/EXECUTABLE ... --ros-args --params-file FILE``
hosts each named node of the rig (the executables of :data:`drive_rig.scenarios.EXECUTABLES`)
in this one process. It is what ``rclcpp_components``' ``component_container`` is to C++
nodes: the nodes are the same classes, with the same topics, parameters (the file's
``/NAME: ros__parameters`` sections), QoS and diagnostics, and any process on the domain
(the recorder, ``ros2 topic echo``) sees them as separate nodes. They share one DDS
participant, so Fast DDS hands a sample from a publisher to a subscription of the same
process without the loopback transport, and no sample waits for another process to be
scheduled: the lockstep loop runs several times faster than across processes
(``rig bench``).

The price is the isolation a process gives: one GIL, so the nodes take turns on one core,
and a crash takes every node of the container down at once (the supervisor in it too: its
watchdog guards a node that falls *silent*, e.g. waits on a lost input, not the container's
own death). The multi-process graph stays the default; ``rig run --mode container`` selects this.

Node names come from the command line (``-r __node:=`` would rename all of them), so each
node reads its own section of the parameter file. The container ends when the plant (the
master, which owns the run's time) is done, or on SIGINT/SIGTERM; each node then drains,
waits for its samples to be acknowledged and publishes its final diagnostics, as a node
process does (drive_ros.main.run_nodes).
"""

from __future__ import annotations

import sys

from drive_core.errors import RigError


def parse_nodes(argv: list[str]) -> list[tuple[str, str, str]]:
    """``NAME=PACKAGE/EXECUTABLE`` arguments -> ``[(name, package, executable), ...]``.

    Raises :class:`RigError` naming a malformed argument, an unknown executable or a name
    given twice.
    """
    from .scenarios import EXECUTABLES

    if not argv:
        raise RigError("container: no nodes given; usage: container NAME=PACKAGE/EXECUTABLE ... "
                       "[--ros-args ...]")
    out, seen = [], set()
    for arg in argv:
        name, eq, target = arg.partition("=")
        package, slash, executable = target.partition("/")
        if not (eq and slash and name and package and executable):
            raise RigError(f"container: {arg!r} is not NAME=PACKAGE/EXECUTABLE")
        if (package, executable) not in EXECUTABLES:
            known = ", ".join(f"{p}/{e}" for p, e in sorted(EXECUTABLES))
            raise RigError(f"container: no rig node {package}/{executable}; known: {known}")
        if name in seen:
            raise RigError(f"container: node name {name!r} given twice")
        seen.add(name)
        out.append((name, package, executable))
    return out


def makers(nodes: list[tuple[str, str, str]]) -> list:
    """One ``make_node()`` per node: its stage class in its node shell, under its name."""
    from drive_ros.main import node_shell

    from .scenarios import NodeSpec, EXECUTABLES

    def maker(shell, stage_cls, name):
        def make():
            try:
                return shell(stage_cls, node_name=name)
            except RigError as exc:     # which of the container's nodes refused
                raise type(exc)(f"node {name}: {exc}") from exc
        return make

    out = []
    for name, package, executable in nodes:
        stage_cls = NodeSpec(package, executable, EXECUTABLES[(package, executable)], {}).stage_class()
        out.append(maker(node_shell(stage_cls), stage_cls, name))
    return out


def main(args=None):
    from rclpy.utilities import remove_ros_args

    from drive_ros.main import run_nodes

    argv = list(sys.argv if args is None else args)
    try:
        nodes = parse_nodes(remove_ros_args(argv)[1:])
    except RigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(run_nodes(makers(nodes), args=argv))


if __name__ == "__main__":
    main()
