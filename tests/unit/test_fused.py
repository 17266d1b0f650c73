"""The fused (compiled) composed run against the per-stage composed run: the same samples.

Equality is exact (``==`` on every float, NaN equal to NaN, same keys, stamps and order of
the sink calls): both paths call the same compiled kernels, so no tolerance is needed.
"""

import dataclasses
import math

import numpy as np
import pytest

from drive_plant.sensors import CurrentADC
from drive_rig import scenarios
from drive_rig.composed import ComposedRun
from drive_rig.scenario_stage import ScenarioStage


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def _run(sc, fused):
    stages = sc.stages()
    run = ComposedRun(stages, fused=fused)
    assert run.fused is fused, run.fused_reason
    calls = []
    counts = run.run(sc.duration, sink=lambda key, t, v: calls.append((key, t, v)))
    return run, stages, calls, counts


def _with(sc, node, **config):
    nodes = dict(sc.nodes)
    nodes[node] = dataclasses.replace(nodes[node], config={**nodes[node].config, **config})
    return dataclasses.replace(sc, nodes=nodes)


def _assert_identical(sc):
    r1, s1, fused, c1 = _run(sc, True)
    r0, s0, per_stage, c0 = _run(sc, False)
    assert len(fused) == len(per_stage)
    for j, (a, b) in enumerate(zip(fused, per_stage)):
        assert _same(a, b), f"sink call {j} differs: fused {a} vs per-stage {b}"
    assert c1 == c0
    # the stages end in the same state
    p1, p0 = s1[0].plant, s0[0].plant
    assert p1.truth() == p0.truth() and p1.measure() == p0.measure()
    assert p1.motor.n_events == p0.motor.n_events
    assert p1.rng.bit_generator.state == p0.rng.bit_generator.state
    for a, b in zip(s1[1:], s0[1:]):
        if hasattr(a, "fused_state"):
            assert np.array_equal(a.fused_state(), b.fused_state(), equal_nan=True), a.name
    return r1, s1, fused


def test_speed_step_fused_equals_per_stage():
    _assert_identical(scenarios.make("speed_step", duration=0.06))


def test_load_step_fused_equals_per_stage():
    r, _, calls = _assert_identical(scenarios.make("load_step", duration=0.2, t_load=0.1))
    assert r.fused_note is None
    est = [v["torque_z"] for k, t, v in calls if k == "load_torque_estimate" and t > 190_000_000]
    assert np.mean(est) == pytest.approx(1.5, abs=0.1)   # the observer did run


def test_overload_meter_trip_fused_equals_per_stage():
    r, _, calls = _assert_identical(scenarios.make("overload", duration=0.7))
    words = [v["status"][0]["message"] for k, t, v in calls if k == "protection_status"]
    assert any(w.startswith("energy meter tripped") for w in words), words


def test_seed_pid_and_open_loop_fused_equal_per_stage():
    _assert_identical(scenarios.make("seed_closed_loop_step", duration=0.03))
    _assert_identical(scenarios.make("seed_open_loop_step", duration=0.02))


def test_nan_command_is_handed_over_to_the_per_stage_loop():
    sc = _with(scenarios.make("speed_step", duration=0.03), "controller", inject_nan_at=0.02)
    r, stages, calls = _assert_identical(sc)
    assert "handed over" in r.fused_note and "0.020000" in r.fused_note
    plant = stages[0]
    assert plant.refusals and "refused non-finite v_ref = nan V" in plant.refusals[0]


def test_overspeed_latch_is_handed_over():
    sc = _with(scenarios.make("speed_step", duration=0.05), "supervisor", omega_max=100.0)
    r, _, calls = _assert_identical(sc)
    assert "supervisor latched" in r.fused_note
    last = [v for k, t, v in calls if k == "protection_status"][-1]["status"][0]
    assert last["values"]["tripped_by"] == "overspeed" and last["level"] == 2


def test_run_without_sink_counts_like_per_stage():
    sc = scenarios.make("overload", duration=0.05)
    c1 = ComposedRun(sc.stages()).run(sc.duration)
    c0 = ComposedRun(sc.stages(), fused=False).run(sc.duration)
    assert c1 == c0


def test_a_stage_without_kernel_falls_back_and_says_which():
    class PlainScenario(ScenarioStage):
        FUSED_ROLE = None

    sc = scenarios.make("speed_step", duration=0.005)
    stages = [PlainScenario(st.config) if isinstance(st, ScenarioStage) else st for st in sc.stages()]
    run = ComposedRun(stages)
    assert not run.fused
    assert "scenario" in run.fused_reason and "PlainScenario" in run.fused_reason
    assert run.run(sc.duration)["shaft"] == 51


def test_adc_noise_blocks_are_the_same_whichever_way_they_are_taken():
    spec = scenarios.make("speed_step").stages()[0].spec
    a = CurrentADC(spec.sensors, np.random.default_rng(7))
    b = CurrentADC(spec.sensors, np.random.default_rng(7))
    one_by_one = [a._normal() for _ in range(2500)]
    in_blocks = np.concatenate([b.normals(n) for n in (1, 1000, 37, 1462)])
    assert np.array_equal(one_by_one, in_blocks)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state


def test_a_stage_overriding_what_its_kernel_mirrors_falls_back():
    class ShiftedScenario(ScenarioStage):
        def _at(self, t_ns, omega_m):
            return super()._at(t_ns + self.dt_ns, omega_m)

    sc = scenarios.make("speed_step", duration=0.005)
    stages = [ShiftedScenario(st.config) if isinstance(st, ScenarioStage) else st for st in sc.stages()]
    run = ComposedRun(stages)
    assert not run.fused and "overrides _at" in run.fused_reason


def test_chunk_boundaries_and_progress_do_not_change_the_samples(monkeypatch):
    from drive_rig import fused

    sc = scenarios.make("load_step", duration=0.12, t_load=0.05)
    _, _, per_stage, _ = _run(sc, False)
    monkeypatch.setattr(fused, "CHUNK", 97)      # many chunks, noise blocks split across them
    seen = []
    run = ComposedRun(sc.stages())
    calls = []
    run.run(sc.duration, sink=lambda key, t, v: calls.append((key, t, v)),
            progress=lambda k, n: seen.append((k, n)))
    assert _same(calls, per_stage)
    ks = [k for k, _ in seen]
    assert len(ks) > 10 and ks == sorted(ks) and seen[-1] == (1200, 1200)


def test_inertia_schedule_runs_per_stage_and_says_why():
    """The plant's flywheel schedule (J_extra_profile) is applied between periods in Python,
    so a run with it is not fused; with an empty schedule (0 kg m^2) the per-stage run it
    falls back to gives the fused run's samples bit for bit, and with a real one the
    samples change."""
    sc = scenarios.make("speed_step", duration=0.03)
    zero = _with(sc, "plant", J_extra_profile='{"kind": "constant", "value": 0.0}')
    run = ComposedRun(zero.stages())
    assert not run.fused and "J_extra_profile" in run.fused_reason
    _, _, fused, c1 = _run(sc, True)
    _, _, scheduled, c0 = _run(zero, False)
    assert c1 == c0 and len(fused) == len(scheduled)
    assert all(_same(a, b) for a, b in zip(fused, scheduled))
    flywheel = _with(sc, "plant", J_extra_profile='{"kind": "step", "t0": 0.02, "before": 0.0, "after": 1e-4}')
    _, _, changed, _ = _run(flywheel, False)
    shaft = lambda calls: [v["position"] for k, t, v in calls if k == "shaft"]  # noqa: E731
    assert shaft(changed)[:200] == shaft(fused)[:200] and shaft(changed)[-1] != shaft(fused)[-1]
