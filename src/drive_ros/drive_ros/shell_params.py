"""The parameters every rig node's shell declares beside its stage's (no rclpy import).

The launcher (``drive_rig.graph``) needs their names to route per-node overrides to the
shell rather than the stage, without importing rclpy; :class:`drive_ros.node.StageNode`
declares them. docs/running-nodes.md tabulates them (a test checks the table).
"""

from drive_core.stage import ParamSpec

SHELL_PARAMS = (
    ParamSpec("expected_subscribers", "",
              "per output 'key=n,key=n': wait until each output has n matched subscribers "
              "before publishing (default 1 each)"),
    ParamSpec("input_timeout", 5.0, "wall-clock seconds to wait for an input before declaring it lost "
              "(three times that for the first periods: discovery)"),
    ParamSpec("diagnostics_period", 1.0, "wall-clock seconds between /diagnostics reports"),
    ParamSpec("kill_at", -1.0, "fault injection: the process SIGKILLs itself on reaching this "
              "simulated time [s], as a crashed node would (-1: off)"),
)
MASTER_PARAMS = (
    ParamSpec("duration", 0.0, "simulated seconds to run (0: until stopped)"),
    ParamSpec("pace", "lockstep", "lockstep (deterministic, default) or realtime (wall-clock)"),
    ParamSpec("real_time_factor", 1.0, "simulated seconds per wall second when pace = realtime"),
    ParamSpec("exit_on_finish", False, "exit the process once duration is reached"),
)

#: Names of every shell parameter (a node override with one of these goes to the shell).
SHELL_KEYS = frozenset(p.name for p in SHELL_PARAMS + MASTER_PARAMS)
