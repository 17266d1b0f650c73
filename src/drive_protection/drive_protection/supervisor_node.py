"""ROS node ``supervisor``: protection supervisor with a wall-clock watchdog.

The stage does the protection; this node adds what only a process can know: how long
each watched input has been silent on the wall clock. In lockstep a silent controller
also silences the plant (which waits for the command), so silence is judged against the
protocol: once a measurement period has arrived, the controller owes its command for it;
once that command has come, the plant owes the next measurement. If the one owing falls
silent for ``watchdog_timeout``, the supervisor publishes the limits of the pending period
with torque enable = 0 (the plant then blocks its gates: zero torque) and an ERROR status
naming the silent input.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray

from drive_core.topics import topic_name
from drive_ros.main import stage_main
from drive_ros.node import ERROR, StageNode

from .supervisor_stage import SupervisorStage


class SupervisorNode(StageNode):
    def __init__(self, stage_cls=SupervisorStage, **kwargs):
        super().__init__(stage_cls, **kwargs)
        self.meas_stamp = None      # latest measurement period seen
        self.meas_wall = None       # when it arrived
        self.cmd_stamp = None       # latest command period seen
        self.cmd_wall = None
        self.run_finished = False
        self.create_subscription(DiagnosticArray, topic_name("diagnostics"), self._on_diagnostics, 100)
        self.create_timer(0.05, self._watchdog_tick)

    def _on_diagnostics(self, msg):
        # the plant announces the end of the run: its silence from then on is expected
        for st in msg.status:
            if any(kv.key == "finished" and kv.value == "true" for kv in st.values):
                self.run_finished = True

    def on_input(self, key, t_ns, values):
        now = time.monotonic()
        if key == "voltage_command":
            self.stage.note_command(values)
            self.cmd_stamp, self.cmd_wall = t_ns, now
        elif key == "phase_currents":
            self.meas_stamp, self.meas_wall = t_ns, now

    def _armed(self) -> bool:
        """The watchdog judges silence once the loop has run two periods.

        At start-up the controller's first command can lag the first measurement by the
        discovery time, and each process's first periods load its compiled kernels from the
        cache (a second or more on a loaded machine): a real drive's watchdog has the same
        start-up grace. A node that never starts is caught by the plant's own input timeout.
        """
        return (self.cmd_stamp is not None and self.meas_stamp is not None
                and self.meas_stamp >= 2 * self.stage.dt_ns)

    def _last_seen(self, now):
        """Wall times at which each watched input was last *not owed* (see module doc)."""
        if not self._armed():
            return {k: now for k in self.stage.WATCHED}
        if self.cmd_stamp is None or self.cmd_stamp < self.meas_stamp:
            return {"voltage_command": self.meas_wall, "phase_currents": now}
        return {"voltage_command": now, "phase_currents": max(self.cmd_wall, self.meas_wall)}

    def step_stage(self, t_k, inputs):
        now = time.monotonic()
        return self.stage.step(self.k, t_k, inputs, last_seen=self._last_seen(now), now=now)

    def _watchdog_tick(self):
        if not self.ready or not self._armed() or self.run_finished:
            return  # armed once the loop has run, disarmed at the end of the run
        now = time.monotonic()
        outputs = self.stage.watchdog(self._last_seen(now), now)
        if outputs:
            # the plant waits for the command of the pending period t_m and consults the
            # limits of t_m - dt: a safe-state sample for that period releases it at once
            t_ns = self.stage.last_measurement[0]
            self._publish_outputs(t_ns - self.stage.dt_ns if t_ns >= self.stage.dt_ns else t_ns, outputs)
            status = outputs.get("protection_status", {}).get("status", [{}])[0]
            self.health = (ERROR, status.get("message", "watchdog trip"))
            self.get_logger().error(self.health[1])
            self.publish_diagnostics()


def main(args=None):
    stage_main(SupervisorStage, args=args)


if __name__ == "__main__":
    main()
