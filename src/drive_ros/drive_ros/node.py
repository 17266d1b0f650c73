"""A ROS 2 node hosting one :class:`drive_core.stage.Stage`: the rig's uniform node shell.

The node only moves data: it declares the stage's parameters as ROS parameters, turns
incoming messages into flat values filed by stamp, calls ``stage.step`` when the inputs of
a period are complete (the lockstep protocol of docs/architecture.md), and publishes the
outputs. It counts what it publishes and reports its health on ``/diagnostics``.

Two ways a stage is clocked:

- the *master* (the plant) owns time: it publishes ``t_0``, then advances from ``t_k`` to
  ``t_{k+1}`` once its inputs stamped ``t_k`` are there (or, paced to the wall clock,
  with the latest inputs received);
- every other stage is *reactive*: the stamps of its first non-lagged input define its
  periods, so the same node runs live or against a replayed bag.

Each wait has a wall-clock timeout (``input_timeout``): a missing input is then declared
lost, the stage sees ``None`` (its safe default) and the node reports ERROR.

The shell runs once per delivered sample (about 13 per control period in the 5-node graph),
so its hot path is kept lean: per-input ``(key, lag, inbox)`` slots built once, the master's
end stamp computed once, publishers called without rclpy's per-call type checks, and an
arrival that cannot complete the period being waited for (a sample for a later period while
the current one is known incomplete) only filed, without re-evaluating the period. The
protocol is unchanged; :meth:`drive_core.stage.Stage.missing` must depend only on ``k``
and the inputs available for it (as the plant's does).
"""

from __future__ import annotations

import os
import signal
import time
from collections import defaultdict

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from drive_core.errors import ParameterError
from drive_core.stage import ParamSpec
from drive_core.topics import topic, topic_name, ros_type

from drive_core.cdr import decoder, serializer

from .convert import to_msg
from .qos import qos_for
from .shell_params import MASTER_PARAMS, SHELL_PARAMS

OK, WARN, ERROR = 0, 1, 2
_RUNNING = (OK, "running")

_ROS_TYPES = {bool: "bool", int: "integer", float: "double", str: "string"}


class StageNode(Node):
    """Host ``stage_cls`` as a ROS node (see module docstring)."""

    def __init__(self, stage_cls, node_name: str | None = None, **node_kwargs):
        super().__init__(node_name or stage_cls.name, **node_kwargs)
        self.stage_cls = stage_cls
        master = getattr(stage_cls, "master", False)
        shell_specs = SHELL_PARAMS + (MASTER_PARAMS if master else ())
        stage_values = {p.name: self._declare(p) for p in stage_cls.param_specs()}
        self.shell = {p.name: self._declare(p) for p in shell_specs}
        self.stage = stage_cls(stage_values)          # validates; may raise ParameterError
        self.master = master
        self.ns = self.stage.config["rig_namespace"]
        self.health = (OK, "waiting for peers")
        self.published = defaultdict(int)
        self.lost: set[str] = set()
        self.done = False
        self.finished = False

        # outputs
        self.pubs = {}
        # CDR bytes in and out (drive_core.cdr, byte-exact with rosbags): building rclpy
        # message objects costs more than the rest of a node's period (measured: a raw
        # ping-pong is 1.5-3 x faster than one through message objects)
        self.encoders = {key: serializer(topic(key).msg_type) for key in self.stage.OUTPUTS}
        for key in self.stage.OUTPUTS:
            t = topic(key)
            self.pubs[key] = self.create_publisher(ros_type(t.msg_type), t.name(self.ns), qos_for(key))
        # per output: (publish the CDR bytes, encoder); rclpy's Publisher.publish only adds a
        # type dispatch and a use guard around the same call (one thread spins these nodes)
        self._out = {key: (pub.handle.publish_raw, self.encoders[key]) for key, pub in self.pubs.items()}
        self.expected = self._parse_expected(self.shell["expected_subscribers"])
        self.diag_pub = self.create_publisher(ros_type(topic("diagnostics").msg_type),
                                              topic_name("diagnostics"), qos_for("diagnostics"))
        # inputs, filed by stamp
        self.inputs = self.stage.inputs_used()
        self.inbox: dict[str, dict[int, dict]] = {i.key: {} for i in self.inputs}
        self.latest: dict[str, dict] = {}
        self.subs = []
        for spec in self.inputs:
            t = topic(spec.key)
            self.subs.append((spec, self.create_subscription(
                ros_type(t.msg_type), t.name(self.ns),
                lambda raw, key=spec.key, dec=decoder(t.msg_type): self._on_input(key, *dec(raw)),
                qos_for(spec.key), raw=True)))
        primary = [i for i in self.inputs if i.lag == 0]
        self.primary = primary[0].key if (primary and not master) else None
        self.primary_stamps: list[int] = []     # reactive: stamps of the primary input, in order
        self.kill_at_ns = (int(round(self.shell["kill_at"] * 1e9)) if self.shell["kill_at"] >= 0
                           else None)
        # the hot path's constants (the configuration does not change after start-up)
        self._slots = tuple((i.key, i.lag, self.inbox[i.key]) for i in self.inputs)
        self._lag = {i.key: i.lag for i in self.inputs}
        self._boxes = tuple(self.inbox.values())
        self._no_inputs = dict.fromkeys(i.key for i in self.inputs)   # the step's keys, in order
        self._dt_ns = self.stage.dt_ns
        # the master's end: the same number of periods as a composed run, round(duration / dt)
        duration = self.shell["duration"] if master else 0.0
        self._end_ns = (int(round(duration * 1e9 / self._dt_ns)) * self._dt_ns if duration > 0
                        else None)
        self._hook = self.on_input if type(self).on_input is not StageNode.on_input else None
        self.k = 0
        self.ready = False
        self.wait_started = None
        self.t_ns = 0
        self.wall0 = None
        # (k, wall time) of the master's first period by which every required input had
        # delivered once: the graph is up (first samples between new processes can take
        # seconds); paced mode starts its clock there, and the finished line reports the rate
        # from there as well as the whole run's
        self._graph_up: tuple[int, float] | None = None
        if master:
            if self.shell["pace"] not in ("lockstep", "realtime"):
                raise ParameterError(f"{self.get_name()}.pace: lockstep or realtime, got {self.shell['pace']!r}")
            if not self.shell["real_time_factor"] > 0:
                raise ParameterError(f"{self.get_name()}.real_time_factor: must be > 0, got "
                                     f"{self.shell['real_time_factor']!r}")
        self.create_timer(0.02, self._on_tick)
        self._realtime = master and self.shell["pace"] == "realtime"
        if self._realtime:
            # one period per tick, inputs handled between periods (a paced bench applies each
            # period's latest command); if the graph cannot keep up, time stretches
            period = max(self.stage.dt / self.shell["real_time_factor"], 5e-4)
            self.create_timer(period, self._realtime_tick)
        self.create_timer(self.shell["diagnostics_period"], self.publish_diagnostics)

    # -- parameters -----------------------------------------------------------------
    def _declare(self, spec: ParamSpec):
        # dynamic typing: `-p duration:=1` (an integer) must reach the stage's own check,
        # which accepts it for a float, instead of failing inside rclpy with a traceback
        desc = ParameterDescriptor(description=spec.description, dynamic_typing=True)
        value = self.declare_parameter(spec.name, spec.default, desc).value
        return spec.coerce(value, self.get_name())

    def _parse_expected(self, text: str) -> dict[str, int]:
        out = {key: 1 for key in self.pubs}
        for item in filter(None, (s.strip() for s in text.split(","))):
            key, _, n = item.partition("=")
            if key not in out or not n.strip().isdigit():
                raise ParameterError(f"{self.get_name()}.expected_subscribers: bad item {item!r} "
                                     f"(outputs: {', '.join(out)})")
            out[key] = int(n)
        return out

    # -- transport ------------------------------------------------------------------
    def _on_input(self, key: str, t_ns: int, values: dict) -> None:
        back = key in self.lost
        if back:
            self.lost.discard(key)
            self.get_logger().warn(f"input {key} is back at t = {t_ns * 1e-9:.6f} s")
        self.inbox[key][t_ns] = values
        self.latest[key] = values
        if key == self.primary:
            self.primary_stamps.append(t_ns)
        if self._hook is not None:
            self._hook(key, t_ns, values)
        if self.wait_started is not None and not back:
            # period k is known incomplete and nothing but this sample changed: unless it is
            # the one period k takes from this input, period k stays incomplete
            j = self.k - self._lag[key]
            if j < 0:
                return
            if self.master:
                if t_ns != j * self._dt_ns:
                    return
            elif j >= len(self.primary_stamps) or t_ns != self.primary_stamps[j]:
                return
        self._advance()

    def on_input(self, key: str, t_ns: int, values: dict) -> None:
        """Hook for subclasses (the supervisor checks commands here); default nothing."""

    def publish(self, key: str, t_ns: int, values: dict) -> None:
        publish, encode = self._out[key]
        publish(encode(t_ns, values))
        self.published[key] += 1

    def _publish_outputs(self, t_out: int, outputs: dict) -> None:
        out, published = self._out, self.published
        for key, values in outputs.items():
            publish, encode = out[key]
            publish(encode(t_out, values))
            published[key] += 1

    def _check_ready(self) -> bool:
        for key, pub in self.pubs.items():
            if pub.get_subscription_count() < self.expected[key]:
                return False
        for spec, sub in self.subs:
            # an input that has delivered samples had its publisher, even if it is gone by
            # now (a replay player that published its bag and exited before this tick)
            if not spec.optional and sub.get_publisher_count() < 1 and spec.key not in self.latest:
                return False
        return True

    # -- stepping -------------------------------------------------------------------
    def _period_stamp(self, k: int) -> int | None:
        if self.master:
            return k * self.stage.dt_ns
        if k < len(self.primary_stamps):
            return self.primary_stamps[k]
        return None

    def _available(self, k: int) -> dict:
        """The inputs of period ``k`` that are there (a lost one as ``None``)."""
        avail = {}
        lost = self.lost
        if self.master:
            dt_ns = self._dt_ns
            for key, lag, box in self._slots:
                j = k - lag
                if j >= 0 and j * dt_ns in box:
                    avail[key] = box[j * dt_ns]
                elif key in lost:
                    avail[key] = None
        else:
            stamps = self.primary_stamps
            n = len(stamps)
            for key, lag, box in self._slots:
                j = k - lag
                if 0 <= j < n and stamps[j] in box:
                    avail[key] = box[stamps[j]]
                elif key in lost:
                    avail[key] = None
        return avail

    def _advance(self) -> None:
        if not self.ready or self.finished:
            return
        if self._realtime:
            self._realtime_tick()   # an input may complete a period that is already due
            return
        master, end, stamps, lost = self.master, self._end_ns, self.primary_stamps, self.lost
        while True:
            k = self.k
            if master:
                t_k = k * self._dt_ns
                if end is not None and t_k >= end:
                    self._master_done(t_k)
                    return
            elif k < len(stamps):
                t_k = stamps[k]
            else:
                return
            avail = self._available(k)
            missing = self.stage.missing(k, avail)
            if missing and lost:
                missing = [m for m in missing if m not in lost]
            if missing:
                if self.wait_started is None:
                    self.wait_started = (time.monotonic(), tuple(missing))
                return
            self._do_step(t_k, {**self._no_inputs, **avail})

    def step_stage(self, t_k: int, inputs: dict) -> dict:
        """Call the stage for period ``k`` (subclasses add what only the node knows)."""
        return self.stage.step(self.k, t_k, inputs)

    def _do_step(self, t_k: int, inputs: dict) -> None:
        if self.kill_at_ns is not None and t_k >= self.kill_at_ns:
            os.kill(os.getpid(), signal.SIGKILL)   # a crash: no final counts, nothing flushed
        self.wait_started = None
        if self._graph_up is None and self.master and all(
                spec.key in self.latest for spec in self.inputs if not spec.optional):
            self._graph_up = (self.k, time.monotonic())
        outputs = self.step_stage(t_k, inputs)
        t_out = t_k + self._dt_ns if self.stage.leading else t_k
        self._publish_outputs(t_out, outputs)
        self.t_ns = t_out
        # forget inputs older than the largest lag can need
        keep_from = self._period_stamp(self.k - 1 if self.k > 0 else 0)
        if keep_from is not None:
            for box in self._boxes:
                if box:
                    for stamp in [s for s in box if s < keep_from]:
                        del box[stamp]
        self.k += 1
        if self.health is not _RUNNING and self.health[0] == OK:
            self.health = _RUNNING

    def _master_done(self, t_k: int) -> bool:
        if not self.master:
            return False
        if self._end_ns is not None and t_k >= self._end_ns:
            self.finished = True
            self.health = (self.health[0], f"finished at t = {t_k * 1e-9:.6f} s" if self.health[0] == OK
                           else self.health[1])
            wall = time.monotonic() - (self.wall0 or time.monotonic())
            rate = self.k / wall if wall > 0 else float("nan")
            up = ""
            if self._graph_up is not None and self.k > self._graph_up[0]:
                k_up, wall_up = self._graph_up
                up = (f" ({(self.k - k_up) / (time.monotonic() - wall_up):.1f} periods/s from period "
                      f"{k_up}, once every input had delivered)")
            self.publish_diagnostics()
            self.get_logger().info(f"finished: {self.k} periods, t = {t_k * 1e-9:.6f} s, "
                                   f"{wall:.3f} s wall, {rate:.1f} periods/s{up}")
            if self.shell["exit_on_finish"]:
                self.done = True
            return True
        return False

    def _on_tick(self) -> None:
        if not self.ready:
            if not self._check_ready():
                return
            self.ready = True
            self.health = _RUNNING
            if self.master or self.stage.leading:
                initial = self.stage.initial_outputs()
                if initial:
                    self._publish_outputs(0, initial)
            self.wall0 = time.monotonic()
            self._advance()
            return
        if self.wait_started is not None and not self.finished:
            started, missing = self.wait_started
            # the first periods also wait out discovery, which can take seconds under load
            allowance = self.shell["input_timeout"] * (3.0 if self.k < 2 else 1.0)
            if time.monotonic() - started > allowance:
                for key in missing:
                    self.lost.add(key)
                msg = (f"input(s) {', '.join(missing)} lost: nothing for period "
                       f"t = {self._period_stamp(self.k) * 1e-9:.6f} s within "
                       f"{self.shell['input_timeout']:.1f} s")
                self.health = (ERROR, msg)
                self.get_logger().error(msg)
                self.publish_diagnostics()
                self.wait_started = None
                self._advance()

    # Paced mode is lockstep held to the wall clock: a period is stepped when it is due AND
    # its own inputs have come (a command applied late or held over several periods would
    # destabilise the current loop); an input that stays away past ``input_timeout`` is
    # declared lost as in lockstep. If the graph cannot keep up, simulated time stretches.
    # The clock starts once every required input of this node has delivered a first sample: until
    # then each period is due as soon as it is complete, because the first sample of a new
    # writer-reader pair can take seconds (ros-on-pypi.md: median 1.6 s), which is the graph
    # coming up, not its pace; counted, a run that then kept up exactly was "behind" from its
    # first periods.
    def _realtime_tick(self) -> None:
        if not self.ready or self.finished:
            return
        rate = self.shell["real_time_factor"] / self.stage.dt      # periods per wall second
        now = time.monotonic()
        due = int((now - self.wall0) * rate) if self._graph_up is not None else self.k + 1
        if self.k >= due:
            return
        t_k = self._period_stamp(self.k)
        if self._master_done(t_k):
            return
        avail = self._available(self.k)
        missing = [m for m in self.stage.missing(self.k, avail) if m not in self.lost]
        if missing:
            if self.wait_started is None:
                self.wait_started = (now, tuple(missing))
            return   # this period's inputs are still on their way: the next tick or input retries
        inputs = {spec.key: avail.get(spec.key, self.latest.get(spec.key)) for spec in self.inputs}
        if self._graph_up is None:
            # period k is due now, k + 1 one period later (_do_step decides whether the graph
            # is up from this period on)
            self.wall0 = now - self.k / rate
        self._do_step(t_k, inputs)
        if due - self.k > 10 and self.health[0] == OK:
            self.health = (WARN, f"cannot keep up with real time: {due - self.k} periods behind")

    def pending(self) -> bool:
        """Inputs received for periods not processed yet (a reactive node's backlog)."""
        if self.master or self.finished:
            return False
        t_k = self._period_stamp(self.k)
        return t_k is not None   # a primary stamp beyond the last processed period exists

    def on_shutdown(self, timeout_s: float = 4.0) -> None:
        """Before the node goes: wait until every subscriber acknowledged every sample.

        A reliable writer's history dies with the node, so a recorder still a few hundred
        samples behind would otherwise lose them.
        """
        from rclpy.duration import Duration

        end = time.monotonic() + timeout_s
        for key, pub in self.pubs.items():
            left = max(0.0, end - time.monotonic())
            if not pub.wait_for_all_acked(Duration(seconds=left)):
                self.get_logger().warn(f"{key}: not every sample was acknowledged within {timeout_s:.0f} s")

    # -- health ---------------------------------------------------------------------
    def publish_diagnostics(self, final: bool = False) -> None:
        level, message = self.health
        values = {"k": str(self.k), "t": f"{self.t_ns * 1e-9:.9f}"}
        if final:
            values["final"] = "true"     # the recorder's completeness check waits for this
        for key in self.pubs:
            values[f"published:{topic(key).name(self.ns)}"] = str(self.published[key])
        if self.lost:
            values["lost_inputs"] = ",".join(sorted(self.lost))
        if self.finished:
            values["finished"] = "true"   # the master's end of run: watchdogs stand down
        values.update(self.extra_diagnostics())
        status = {"level": level, "name": self.get_fully_qualified_name(), "message": message,
                  "hardware_id": self.stage_cls.__name__, "values": values}
        self.diag_pub.publish(to_msg("diagnostics", self.t_ns, {"status": [status]}))

    def extra_diagnostics(self) -> dict:
        return {}
