"""``rig bench``: throughput of the rig, as ratios measured side by side in one run.

1. Lockstep control steps per second through the ROS graph (plant, controller,
   supervisor, observer, scenario as separate processes; with and without the recorder)
   against the raw rclpy ping-pong round-trip rate between two processes measured
   in the same run. One control step crosses two hops on its critical path (plant ->
   controller -> plant, with plant -> supervisor -> plant in parallel), the same as one
   ping-pong round trip, so *per hop* the ratio is steps/s over round trips/s.
2. Composed-mode simulated seconds per wall second (the same stages in one process,
   no middleware, no bag) against gym-electric-motor's DC motor environment stepped at
   the same time step in the same run. The composed figure is the fused run (the whole
   loop compiled, :mod:`drive_rig.fused`; its kernels are compiled, or loaded from numba's
   cache, before the timing starts); the per-stage Python run of the same stages is
   printed beside it for context.
3. ``rig bench --im`` (issue 3): the induction-motor rig's ``im_steady_state`` composed,
   fused (whole loop compiled) with and without its bag and beside it the per-stage loop
   (:func:`im_composed_rate`), the 4000 s run's wall time extrapolated from a segment or
   (``--full``) measured; :func:`im_accuracy` gives the accuracy cost of the control period
   and of the plant's step against finer references.

Absolute numbers on this machine are noisy; the ratios are what the README reports.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
import time
from pathlib import Path

from drive_core.errors import RigError

from . import scenarios
from .composed import ComposedRun

_RATE = re.compile(r"finished: (\d+) periods, t = [0-9.]+ s, ([0-9.]+) s wall, ([0-9.]+) periods/s")


def minimal_loop(sc: scenarios.Scenario) -> scenarios.Scenario:
    """The scenario with only the control loop: plant, controller and reference (no supervisor,
    no observer, no load machine command)."""
    import dataclasses

    nodes = {}
    for name in ("plant", "controller", "scenario"):
        spec = sc.nodes[name]
        cfg = dict(spec.config)
        if name in ("plant", "controller"):
            cfg["use_protection"] = False
        if name == "plant":
            cfg["use_load"] = False
        nodes[name] = dataclasses.replace(spec, config=cfg)
    return dataclasses.replace(sc, nodes=nodes)


def graph_steps_per_second(duration: float, record: bool, dt: float = 1e-4,
                           minimal: bool = False, container: bool = False) -> dict:
    """Lockstep periods per wall second of the speed-step graph, from the plant's own count;
    ``container``: its nodes in one container process (drive_rig.container)."""
    from .graph import run_graph

    sc = scenarios.make("speed_step", duration=duration, dt=dt)
    if minimal:
        sc = minimal_loop(sc)
    tmp = Path(tempfile.mkdtemp(prefix="rig-bench-"))
    bag = tmp / "bag" if record else None
    g = run_graph(sc, bag, log_dir=tmp / "logs", container=container)
    text = g.logs["plant"].read_text(errors="replace")
    m = _RATE.search(text)
    if not m:   # the logs stay in tmp for a look
        raise RigError(f"plant did not report its rate (logs in {tmp}); log tail: {text[-800:]}")
    shutil.rmtree(tmp, ignore_errors=True)
    return {"periods": int(m.group(1)), "wall_s": float(m.group(2)),
            "steps_per_s": float(m.group(3)), "record": record,
            "recorder": g.recorder_report.splitlines()[0] if g.recorder_report else ""}


def composed_sim_seconds_per_wall_second(duration: float, dt: float = 1e-4, fused: bool = True) -> dict:
    """Speed-step scenario (plant, cascade controller, supervisor, observer, scenario)
    composed in this process, no sink; ``fused`` selects the compiled loop."""
    sc = scenarios.make("speed_step", duration=duration, dt=dt)
    run = ComposedRun(sc.stages(), fused=fused)
    if fused and not run.fused:
        raise RigError(f"the fused composed run is not available: {run.fused_reason}")
    t0 = time.perf_counter()
    run.run(sc.duration)
    wall = time.perf_counter() - t0
    steps = int(round(duration / dt))
    return {"steps_per_s": steps / wall, "sim_seconds_per_wall_second": duration / wall, "dt": dt,
            "fused": fused, "hand_over": run.fused_note, "sim_s": duration, "wall_s": wall}


def im_composed_rate(duration: float = 100.0, dt: float = 2e-4, record_every: int | None = None,
                     bag: bool = True, fused: bool = True) -> dict:
    """Issue 3's speed figure: the unscaled ``im_steady_state`` (IM plant, sensorless IRFOC
    with the global estimator, supervisor, scenario) composed in this process, ``duration``
    seconds of it, fused (the whole loop compiled, :mod:`drive_rig.fused_im`) or with
    ``fused=False`` the per-stage loop, with its bag when ``bag``: the periodic topics every
    ``record_every`` periods (default: the 4000 s run's own default,
    :func:`drive_rig.scenarios.im_steady_state`), :class:`drive_rig.composed.DecimatedSink`.
    Returns the wall and CPU time, simulated seconds per wall second, the cost per control
    period [us] and the 4000 s experiment's wall time extrapolated linearly from it (the
    per-period cost does not depend on the time in the run: steady operation, no events;
    ``duration = 4000`` is the real run)."""
    from .bagio import BagWriter
    from .composed import DecimatedSink

    if record_every is None:
        record_every = scenarios.make("im_steady_state", dt=dt).record_every
    tmp = Path(tempfile.mkdtemp(prefix="rig-bench-im-"))
    # kernels and the bag writer's modules loaded before the timing
    warm = scenarios.make("im_steady_state", duration=0.01, dt=dt)
    with BagWriter(tmp / "warm", description=warm.describe()) as writer:
        ComposedRun(warm.stages(), fused=fused).run(warm.duration, sink=writer.write)
    sc = scenarios.make("im_steady_state", duration=duration, dt=dt, record_every=record_every)
    run = ComposedRun(sc.stages(), fused=fused)
    if fused and not run.fused:
        raise RigError(f"the fused IM run is not available: {run.fused_reason}")
    loop = "fused (compiled)" if run.fused else f"per-stage loop ({run.fused_reason})"
    t0, c0 = time.perf_counter(), time.process_time()
    messages = None
    if bag:
        with BagWriter(tmp / "bag", description=sc.describe()) as writer:
            run.run(sc.duration, sink=DecimatedSink(writer.write, run.dt_ns, record_every))
        messages = sum(writer.counts.values())
    else:
        run.run(sc.duration)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    shutil.rmtree(tmp, ignore_errors=True)   # hundreds of MB per long run
    n = int(round(duration / dt))
    # cpu: this process's CPU time, less sensitive than the wall time to the other jobs
    return {"sim_s": duration, "dt": dt, "record_every": record_every if bag else None,
            "messages": messages, "wall_s": wall, "cpu_s": cpu,
            "sim_seconds_per_wall_second": duration / wall,
            "sim_seconds_per_cpu_second": duration / cpu,
            "us_per_period": wall / n * 1e6, "cpu_us_per_period": cpu / n * 1e6,
            "wall_4000s_extrapolated_s": 4000.0 / duration * wall,
            "cpu_4000s_extrapolated_s": 4000.0 / duration * cpu, "loop": loop,
            "hand_over": run.fused_note}


def im_accuracy(thermal_time_scale: float = 100.0, duration: float = 40.0) -> dict:
    """The accuracy cost of the control period and of the plant's integration step on
    ``im_steady_state`` (its findings: speed error at the start and end, drift, plant and
    estimated temperatures), composed, full bags: the rig's ``dt = 200 us``; the same with
    twice the plant's RK4 substeps (integration only); and ``dt = 100 us`` (control rate and
    integration, the fine-step reference). The thermal time scale keeps the runs short (the
    electrical and speed dynamics are the unscaled run's, the thermal steps scale with it)."""
    import dataclasses

    from drive_plant.induction_motor import default_substeps

    from .analysis import analyse
    from .experiment import run_composed

    out = {}
    for label, dt, sub in (("dt=200us", 2e-4, 1), ("dt=200us, 2x substeps", 2e-4, 2),
                           ("dt=100us", 1e-4, 1)):
        sc = scenarios.make("im_steady_state", thermal_time_scale=thermal_time_scale,
                            duration=duration, dt=dt)
        plant = sc.nodes["plant"]
        if sub != 1:
            from drive_core.machines import load_machine

            n = default_substeps(load_machine(plant.config["machine"]).parameters, dt)
            plant = dataclasses.replace(plant, config={**plant.config, "substeps": sub * n})
            sc = dataclasses.replace(sc, nodes={**sc.nodes, "plant": plant})
        bag = Path(tempfile.mkdtemp(prefix="rig-bench-im-acc-")) / "bag"
        t0 = time.perf_counter()
        run_composed(sc, bag)
        wall = time.perf_counter() - t0
        d = analyse(sc, bag)["metrics"]["im_steady_state"]
        shutil.rmtree(bag.parent, ignore_errors=True)
        out[label] = {k: d.get(k) for k in ("error_start_rpm", "error_end_rpm", "drift_rpm",
                                            "T_stator_end", "T_rotor_end", "T_stator_est_end",
                                            "T_rotor_est_end")}
        out[label]["wall_s"] = wall
    return out


def im_bench_line(quick: bool = False, accuracy: bool = False, full: bool = False) -> str:
    """The ``rig bench --im`` lines, measured side by side in this run: the fused loop on a
    segment of the 4000 s run (100 s, ``quick`` 20 s; ``full``: the whole 4000 s) with and
    without its bag, the per-stage loop on 2 s (``quick`` 0.5 s) with the bag, and their
    ratio; with ``accuracy`` :func:`im_accuracy` (minutes)."""
    seg = 4000.0 if full else (20.0 if quick else 100.0)
    r = im_composed_rate(seg, bag=True)
    r0 = im_composed_rate(seg, bag=False)
    rp = im_composed_rate(0.5 if quick else 2.0, bag=True, fused=False)
    how = "the whole run" if full else f"extrapolated from {seg:g} s of it"
    ratio = rp["cpu_us_per_period"] / r["cpu_us_per_period"]
    lines = [
        "rig bench --im (issue 3: the 4000 s im_steady_state, composed, dt = 200 us; target >= 50 sim s / wall s)",
        f"  fused, with bag (every {r['record_every']} periods, {r['messages']} messages): "
        f"{r['sim_seconds_per_wall_second']:.1f} sim s / wall s ({r['sim_seconds_per_cpu_second']:.1f} per CPU s), "
        f"{r['us_per_period']:.2f} us per period (CPU {r['cpu_us_per_period']:.2f} us) -> 4000 s in "
        f"{r['wall_4000s_extrapolated_s']:.0f} s wall, {r['cpu_4000s_extrapolated_s']:.0f} s CPU ({how})",
        f"  fused, without bag:           {r0['sim_seconds_per_wall_second']:.1f} sim s / wall s "
        f"({r0['sim_seconds_per_cpu_second']:.1f} per CPU s), {r0['us_per_period']:.2f} us per period "
        f"(CPU {r0['cpu_us_per_period']:.2f} us)",
        f"  per-stage loop, with bag:     {rp['sim_seconds_per_wall_second']:.2f} sim s / wall s, "
        f"{rp['us_per_period']:.1f} us per period (CPU {rp['cpu_us_per_period']:.1f} us, {rp['sim_s']:g} s)",
        f"  fused / per-stage (CPU per period): {ratio:.0f} x"]
    res = {"fused_with_bag": r, "fused_without_bag": r0, "per_stage_with_bag": rp,
           "ratio_cpu": ratio}
    if accuracy:
        acc = res["accuracy"] = im_accuracy()
        lines.append("  accuracy (im_steady_state, thermal time / 100, 40 s):")
        for label, a in acc.items():
            lines.append(f"    {label:22s} error end {a['error_end_rpm']:+.3f} r/min, drift "
                         f"{a['drift_rpm']:+.3f} r/min, stator/rotor {a['T_stator_end']:.2f}/"
                         f"{a['T_rotor_end']:.2f} degC, estimated {a['T_stator_est_end']:.2f}/"
                         f"{a['T_rotor_est_end']:.2f} degC")
    return "\n".join(lines + ["", "json: " + json.dumps(res, default=str)])


def run_bench(duration: float = 3.0, quick: bool = False, dt: float = 1e-4) -> str:
    from .bench_reference import gem_dc_steps_per_second, rclpy_pingpong_rate

    ping_s = 1.0 if quick else duration
    sim_s = 0.2 if quick else 1.0
    results = {}
    results["pingpong_events"] = rclpy_pingpong_rate(duration_s=ping_s, executor="events")
    results["graph_minimal"] = graph_steps_per_second(sim_s, record=False, dt=dt, minimal=True)
    results["graph"] = graph_steps_per_second(sim_s, record=False, dt=dt)
    results["graph_recorded"] = graph_steps_per_second(sim_s, record=True, dt=dt)
    results["container"] = graph_steps_per_second(sim_s, record=False, dt=dt, container=True)
    results["container_recorded"] = graph_steps_per_second(sim_s, record=True, dt=dt, container=True)
    results["pingpong_events_after"] = rclpy_pingpong_rate(duration_s=ping_s, executor="events")
    from .fused import warm_up

    results["fused_warm_up_s"] = warm_up(im=False)
    fused_s = 10.0 if quick else 50.0
    results["composed"] = composed_sim_seconds_per_wall_second(fused_s, dt=dt, fused=True)
    results["composed_per_stage"] = composed_sim_seconds_per_wall_second(sim_s, dt=dt, fused=False)
    results["gem"] = gem_dc_steps_per_second(dt=dt, n_steps=int(sim_s / dt))
    rt = 0.5 * (results["pingpong_events"]["round_trips_per_s"]
                + results["pingpong_events_after"]["round_trips_per_s"])
    g, gr = results["graph"]["steps_per_s"], results["graph_recorded"]["steps_per_s"]
    gm = results["graph_minimal"]["steps_per_s"]
    gc, gcr = results["container"]["steps_per_s"], results["container_recorded"]["steps_per_s"]
    c, ge = results["composed"]["sim_seconds_per_wall_second"], results["gem"]["sim_seconds_per_wall_second"]
    lines = [
        "rig bench (ratios measured side by side in this run)",
        f"  rclpy ping-pong, 2 processes, EventsExecutor: {rt:,.0f} round trips/s "
        f"({2 * rt:,.0f} hops/s)",
        f"  lockstep loop, plant + controller + reference: {gm:,.0f} steps/s  -> {gm / rt:.2f} of ping-pong per hop",
        f"  lockstep graph, 5 node processes:           {g:,.0f} steps/s  -> {g / rt:.2f} of ping-pong per hop "
        f"(target >= 0.80)",
        f"  lockstep graph + recorder:                  {gr:,.0f} steps/s  -> {gr / rt:.2f} per hop",
        f"  the 5 nodes in one container process:       {gc:,.0f} steps/s  -> {gc / rt:.2f} of ping-pong per hop "
        f"(target >= 0.80)",
        f"  container + recorder process:               {gcr:,.0f} steps/s  -> {gcr / rt:.2f} per hop",
        f"  composed, fused (whole loop compiled):      {c:,.3f} sim s / wall s "
        f"({results['composed']['steps_per_s']:,.0f} steps/s; kernels compiled or loaded "
        f"from cache before timing: {results['fused_warm_up_s']:.2f} s)",
        f"  composed, per-stage Python (context):       "
        f"{results['composed_per_stage']['sim_seconds_per_wall_second']:,.3f} sim s / wall s "
        f"({results['composed_per_stage']['steps_per_s']:,.0f} steps/s)",
        f"  gym-electric-motor DC env, same dt:         {ge:,.3f} sim s / wall s "
        f"({results['gem']['steps_per_s']:,.0f} steps/s)",
        f"  composed / gym-electric-motor:              {c / ge:.1f} x (target >= 100)",
        "",
        "json: " + json.dumps(results, default=str),
    ]
    return "\n".join(lines)
