"""The composed run: the same stages as the ROS graph, in one process, no middleware.

:class:`ComposedRun` executes the lockstep protocol of docs/architecture.md with direct
calls: per period ``k``, every reactive stage (supervisor, controller, estimators,
scenario) runs as soon as its inputs for ``k`` are there, then the master (the plant)
advances to ``t_{k+1}``. Each output goes to a *sink* (a :class:`drive_rig.bagio.BagWriter`
for a recording), so the composed run writes the same topics, stamps and values as the
graph's recorder.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Callable, Iterable

from drive_core.errors import RigError
from drive_core.stage import Stage
from drive_core.topics import topic

Sink = Callable[[str, int, dict], None]   # (topic key, t_ns, flat values)


class ComposedRun:
    """Run ``stages`` (exactly one master) in lockstep, in this process."""

    def __init__(self, stages: Iterable[Stage]):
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
        every = max(1, n_steps // 100)
        for k in range(n_steps + 1):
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


def check_outputs_known(stages: Iterable[Stage]) -> None:
    """Every declared output is a known topic (a typo fails before the run, not in it)."""
    for s in stages:
        for key in s.OUTPUTS:
            topic(key)
