"""The composed run: the same stages as the ROS graph, in one process, no middleware.

:class:`ComposedRun` executes the lockstep protocol of docs/architecture.md with direct
calls: per period ``k``, every reactive stage (supervisor, controller, estimators,
scenario) runs as soon as its inputs for ``k`` are there, then the master (the plant)
advances to ``t_{k+1}``. Each output goes to a *sink* (a :class:`drive_rig.bagio.BagWriter`
for a recording), so the composed run writes the same topics, stamps and values as the
graph's recorder.

When every stage provides a compiled kernel (the DC rig), the loop runs compiled instead
(:mod:`drive_rig.fused`, the same kernels the stages call, the same samples bit for bit);
otherwise, or with ``fused=False``, the stages' Python ``step`` methods are called, and
:attr:`ComposedRun.fused_reason` says why (e.g. which stage lacks a kernel).
"""

from __future__ import annotations

import logging
from collections import defaultdict
from typing import Callable, Iterable

from drive_core.errors import RigError
from drive_core.stage import Stage
from drive_core.topics import topic

Sink = Callable[[str, int, dict], None]   # (topic key, t_ns, flat values)


class ComposedRun:
    """Run ``stages`` (exactly one master) in lockstep, in this process."""

    def __init__(self, stages: Iterable[Stage], fused: bool = True):
        self.stages = list(stages)
        masters = [s for s in self.stages if s.master]
        if len(masters) != 1:
            raise RigError(f"a composed run needs exactly one master stage (the plant), got {len(masters)}")
        self.master = masters[0]
        self.reactive = [s for s in self.stages if not s.master]
        dts = {s.dt_ns for s in self.stages}
        if len(dts) != 1:
            raise RigError(f"all stages must share one control period dt; got "
                           f"{sorted(d * 1e-9 for d in dts)} s")
        self.dt_ns = self.master.dt_ns
        self.store: dict[str, dict[int, dict]] = defaultdict(dict)
        self.counts: dict[str, int] = defaultdict(int)
        #: why the compiled (fused) loop is not used; None when it is
        self.fused_reason: str | None = "fused=False"
        #: a hand-over from the fused to the per-stage loop in the last run, in words
        self.fused_note: str | None = None
        self._plan = None
        if fused:
            from .fused import FusedPlan

            self._plan = FusedPlan(self.stages)
            self.fused_reason = self._plan.reason
            if self._plan.reason:
                logging.getLogger(__name__).info("composed run: per-stage loop (%s)", self._plan.reason)

    @property
    def fused(self) -> bool:
        """The next :meth:`run` uses the compiled loop."""
        return self.fused_reason is None

    def _emit(self, t_ns: int, outputs: dict, sink: Sink | None) -> None:
        for key, values in outputs.items():
            self.store[key][t_ns] = values
            self.counts[key] += 1
            if sink is not None:
                sink(key, t_ns, values)

    def _gather(self, stage: Stage, k: int) -> dict:
        avail = {}
        for spec in stage.inputs_used():
            j = k - spec.lag
            if j < 0:
                continue
            box = self.store.get(spec.key)
            if box is not None and j * self.dt_ns in box:
                avail[spec.key] = box[j * self.dt_ns]
        return avail

    def run(self, duration: float, sink: Sink | None = None,
            progress: Callable[[int, int], None] | None = None) -> dict[str, int]:
        """Simulate ``duration`` seconds; returns the per-topic message counts."""
        n_steps = int(round(duration * 1e9 / self.dt_ns))
        if n_steps <= 0:
            raise RigError(f"duration {duration!r} s is shorter than one period")
        self._emit(0, self.master.initial_outputs(), sink)
        for s in self.reactive:
            if s.leading:
                self._emit(0, s.initial_outputs(), sink)
        k_start = 0
        self.fused_note = None
        if self._plan is not None and self._plan.ok:
            from .fused import run_fused

            k_start = run_fused(self, self._plan, n_steps, sink, progress)
            # the stages' state has moved on: another run() of them takes the per-stage loop
            self._plan = None
            self.fused_reason = "the stages have run once in this ComposedRun"
        every = max(1, n_steps // 100)
        for k in range(k_start, n_steps + 1):
            t_k = k * self.dt_ns
            pending = list(self.reactive)
            while pending:
                progressed = False
                for s in list(pending):
                    avail = self._gather(s, k)
                    if s.missing(k, avail):
                        continue
                    outputs = s.step(k, t_k, {i.key: avail.get(i.key) for i in s.inputs_used()})
                    self._emit(t_k + self.dt_ns if s.leading else t_k, outputs, sink)
                    pending.remove(s)
                    progressed = True
                if not progressed:
                    waits = {s.name: s.missing(k, self._gather(s, k)) for s in pending}
                    raise RigError(f"composed run stalled at t = {t_k * 1e-9:.6f} s: "
                                   + "; ".join(f"{n} waits for {', '.join(m)}" for n, m in waits.items()))
            if k == n_steps:
                break
            avail = self._gather(self.master, k)
            missing = self.master.missing(k, avail)
            if missing:
                raise RigError(f"composed run: the plant misses {', '.join(missing)} at "
                               f"t = {t_k * 1e-9:.6f} s (is a stage producing it missing?)")
            outputs = self.master.step(k, t_k, {i.key: avail.get(i.key) for i in self.master.inputs_used()})
            self._emit(t_k + self.dt_ns, outputs, sink)
            # keep two periods: the largest lag is one
            if k >= 2:
                old = (k - 2) * self.dt_ns
                for box in self.store.values():
                    box.pop(old, None)
            if progress is not None and (k % every == 0):
                progress(k, n_steps)
        if progress is not None:
            progress(n_steps, n_steps)
        return dict(self.counts)


class DecimatedSink:
    """A sink that records the periodic topics at every ``every``-th period only.

    A long composed run (the 4000 s ``im_steady_state``: 20 M periods) cannot record every
    period. A message of a periodic topic stamped ``t_ns`` is passed on when its period
    index ``k = t_ns // dt_ns`` is a multiple of ``every`` (stamps ``t_{k+1}`` of the plant and
    the scenario count by their own period); the event topics (:data:`EVENT_TOPICS`, e.g.
    the supervisor's status on a change) are always passed on. :attr:`produced` counts what
    the run produced, :attr:`meant` what was meant to be written, per topic key;
    :meth:`report` compares ``meant`` with what the writer wrote.

    Parameters
    ----------
    sink : callable ``(key, t_ns, values)``
        The writer (e.g. :meth:`drive_rig.bagio.BagWriter.write`).
    dt_ns : int
        Control period [ns].
    every : int
        Decimation N >= 1 (1: everything).
    """

    EVENT_TOPICS = frozenset({"protection_status", "description", "diagnostics"})

    def __init__(self, sink: Sink, dt_ns: int, every: int):
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise RigError(f"record_every must be an integer >= 1, got {every!r}")
        self.sink, self.dt_ns, self.every = sink, int(dt_ns), every
        self.stride = self.dt_ns * every
        self.produced: dict[str, int] = defaultdict(int)
        self.meant: dict[str, int] = defaultdict(int)

    def __call__(self, key: str, t_ns: int, values: dict) -> None:
        self.produced[key] += 1
        if t_ns % self.stride == 0 or key in self.EVENT_TOPICS:
            self.meant[key] += 1
            self.sink(key, t_ns, values)

    def report(self, written: dict[str, int], namespace: str | None = None) -> tuple[bool, dict]:
        """:func:`drive_rig.recording_report.completeness` of ``meant`` (by topic name) against
        ``written`` (the writer's counts by topic name), with ``record_every`` and the
        produced counts added."""
        from drive_core import topics as _topics

        from .recording_report import completeness

        ns = namespace or _topics.DEFAULT_NAMESPACE
        meant = {topic(k).name(ns): n for k, n in self.meant.items()}
        written = {n: c for n, c in written.items() if n != topic("description").name(ns)}
        ok, rep = completeness(meant, written)
        rep["record_every"] = self.every
        rep["produced"] = {topic(k).name(ns): n for k, n in self.produced.items()}
        return ok, rep


def check_outputs_known(stages: Iterable[Stage]) -> None:
    """Every declared output is a known topic (a typo fails before the run, not in it)."""
    for s in stages:
        for key in s.OUTPUTS:
            topic(key)
