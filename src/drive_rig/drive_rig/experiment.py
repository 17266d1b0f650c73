"""Run a named experiment end to end: bag, figure, report.

``run_experiment`` builds the scenario, runs it through the ROS graph (default) or
composed in one process, writes the bag under ``bags/``, reads it back, computes the
scenario's findings (``drive_rig.analysis``), and writes a PNG and a short Markdown
report beside the bag.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from drive_core.errors import RigError

from . import scenarios
from .composed import ComposedRun


def bags_dir() -> Path:
    """``bags/`` of the project checkout (or $RIG_BAGS_DIR)."""
    env = os.environ.get("RIG_BAGS_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "src" / "drive_rig").is_dir():
            return parent / "bags"
    return Path.cwd() / "bags"


@dataclass
class ExperimentResult:
    scenario: str
    mode: str
    bag: Path
    png: Path | None = None
    step_png: Path | None = None
    report: Path | None = None
    findings: dict = field(default_factory=dict)
    recorder_report: str = ""
    wall_time: float = 0.0
    ok: bool = True

    def summary(self) -> str:
        lines = [f"{self.scenario} ({self.mode}) finished in {self.wall_time:.1f} s wall",
                 f"  bag:    {self.bag}"]
        if self.png:
            lines.append(f"  figure: {self.png}")
        if self.step_png:
            lines.append(f"  figure: {self.step_png}")
        if self.report:
            lines.append(f"  report: {self.report}")
        for line in self.findings.get("lines", []):
            lines.append(f"  {line}")
        if self.recorder_report:
            first = self.recorder_report.splitlines()[0]
            lines.append(f"  {first}")
        return "\n".join(lines)


class _Progress:
    """One updating line on stderr for long runs."""

    def __init__(self, label: str, enabled: bool):
        self.label, self.enabled, self.last = label, enabled and sys.stderr.isatty(), -1

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * k / max(n, 1))
        if pct != self.last:
            self.last = pct
            sys.stderr.write(f"\r{self.label}: {pct:3d} %")
            if k >= n:
                sys.stderr.write("\n")
            sys.stderr.flush()


def run_composed(scenario: scenarios.Scenario, bag: Path, progress=None) -> tuple[dict, str]:
    """The composed run of ``scenario`` into ``bag``; returns the per-topic counts and the
    recording report (``rig.recording`` in the bag's metadata, the recorder's format).

    ``scenario.record_every`` N > 1 records the periodic topics at every N-th period
    (:class:`drive_rig.composed.DecimatedSink`); the report compares what was meant to be
    written with what was written."""
    import yaml

    from .bagio import BagWriter
    from .composed import DecimatedSink
    from .recorder_node import format_report

    stages = scenario.stages()
    run = ComposedRun(stages)
    loop = "compiled (fused)" if run.fused else f"per-stage ({run.fused_reason})"
    with BagWriter(bag, description=scenario.describe()) as writer:
        sink = DecimatedSink(writer.write, run.dt_ns, scenario.record_every)
        counts = run.run(scenario.duration, sink=sink, progress=progress)
        ok, report = sink.report(writer.counts, writer.namespace)
        report["loop"] = loop + (f"; {run.fused_note}" if run.fused_note else "")
        writer.set_custom_data("rig.recording", yaml.safe_dump(report, sort_keys=True))
    text = format_report(str(bag), ok, report)
    if scenario.record_every > 1:
        text += (f"\n  (composed run, periodic topics recorded every {scenario.record_every} periods; "
                 f"'published' counts what was meant to be written)")
    return counts, text


#: graph: a process per node; container: the nodes in one process; composed: no middleware
MODES = ("graph", "container", "composed")


def run_experiment(name: str, params: dict | None = None, mode: str = "graph",
                   out: Path | None = None, plot: bool = True, progress: bool = True,
                   timeout: float = 1800.0) -> ExperimentResult:
    if mode not in MODES:
        raise RigError(f"run mode must be one of {', '.join(MODES)}, got {mode!r}")
    scenario = scenarios.make(name, **(params or {}))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    bag = Path(out) if out else bags_dir() / f"{name}-{mode}-{stamp}"
    bag.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    result = ExperimentResult(scenario=name, mode=mode, bag=bag)
    if mode == "composed":
        _, result.recorder_report = run_composed(scenario, bag, progress=_Progress(name, progress))
        result.ok = "INCOMPLETE" not in result.recorder_report
    else:
        from .graph import run_graph

        if scenario.record_every != 1:   # the graph's recorder records every message
            import dataclasses

            scenario = dataclasses.replace(scenario, record_every=1)

        container = mode == "container"
        if progress:
            where = "in one container process" if container else "as ROS processes"
            print(f"{name}: running {len(scenario.nodes)} nodes {where} + recorder ...",
                  file=sys.stderr, flush=True)
        g = run_graph(scenario, bag, log_dir=bag.parent / f".{bag.name}.logs", timeout=timeout,
                      container=container)
        result.recorder_report = g.recorder_report
        result.ok = "INCOMPLETE" not in g.recorder_report
    result.wall_time = time.monotonic() - t0
    from .analysis import analyse

    result.findings = analyse(scenario, bag)
    if plot:
        from .bagio import read_bag
        from .plots import plot_recording

        result.png = bag.with_suffix(".png") if bag.suffix == "" else bag.parent / (bag.name + ".png")
        rec = read_bag(bag)
        plot_recording(rec, result.png, title=scenario.title)
        tf = result.findings.get("seed002_tf")
        if tf:
            result.step_png = bag.parent / (bag.name + ".step.png")
            _plot_seed_step(rec, tf, result, scenario, result.step_png)
    result.report = bag.parent / (bag.name + ".md")
    result.report.write_text(report_markdown(scenario, result))
    result.ok = result.ok and result.findings.get("ok", True)
    return result


def report_markdown(scenario: scenarios.Scenario, result: ExperimentResult) -> str:
    lines = [f"# {scenario.title}", "", f"- scenario: `{scenario.name}` ({result.mode} run)",
             f"- bag: `{result.bag.name}`", f"- parameters: `{scenario.parameters}`", ""]
    if result.png:
        lines += [f"![{scenario.name}]({result.png.name})", ""]
    if result.step_png:
        lines += [f"![{scenario.name}: recording vs seed 002 eq. (3)]({result.step_png.name})", ""]
    for line in result.findings.get("lines", []):
        lines.append(f"- {line}")
    if result.findings.get("table"):
        lines += ["", result.findings["table"]]
    if result.recorder_report:
        lines += ["", "```", result.recorder_report, "```"]
    return "\n".join(lines) + "\n"


def _plot_seed_step(rec, tf: dict, result: ExperimentResult, scenario, out: Path) -> None:
    """The recorded speed step beside what seed 002's own transfer function predicts."""
    import numpy as np

    from .metrics import StepMetrics, transfer_function_step
    from .plots import plot_step_comparison

    shaft = rec.topic("shaft")
    sel = shaft.t >= tf["t0"]
    t_end = float(shaft.t[-1] - tf["t0"])
    t_pred, y_pred = transfer_function_step(np.array(tf["num"]), np.array(tf["den"]), t_end,
                                            amplitude=tf["amplitude"])
    m = result.findings["metrics"]
    plot_step_comparison(shaft.t[sel] - tf["t0"], shaft.velocity[sel], t_pred, y_pred, out,
                         reference=tf["reference"],
                         measured_metrics=StepMetrics(**m["step"]),
                         predicted_metrics=StepMetrics(**m["seed002_prediction"]),
                         title=f"{scenario.title}: recording vs seed 002 eq. (3)",
                         labels=("rig recording", "seed eq. (3)" if tf["kind"] == "open"
                                 else "eq. (3) with the same PID"))
