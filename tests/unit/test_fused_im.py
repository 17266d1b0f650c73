"""The fused (compiled) IM composed run against the per-stage run: the same samples.

As in test_fused.py the equality is exact (``==`` on every float, NaN equal to NaN, the same
keys, stamps and order of the sink calls, the same counts and final stage states): both paths
call the same kernels (drive_plant.im_kernels, drive_control.irfoc_kernels,
drive_protection.protection_kernels, drive_core.profile_kernels).
"""

import math

import numpy as np
import pytest

from drive_core.im_params import ThermalParams
from drive_core.machines import load_machine
from drive_plant import im_kernels as imk
from drive_plant.deep_bar import DeepBarRotor
from drive_plant.thermal import ThermalNetwork
from drive_rig import scenarios
from drive_rig.composed import ComposedRun, DecimatedSink

from test_fused import _same, _with


def _run(sc, fused, sink_every=None):
    stages = sc.stages()
    run = ComposedRun(stages, fused=fused)
    assert run.fused is fused, run.fused_reason
    calls = []
    sink = lambda key, t, v: calls.append((key, t, v))  # noqa: E731
    deci = DecimatedSink(sink, run.dt_ns, sink_every) if sink_every else None
    counts = run.run(sc.duration, sink=deci or sink)
    return run, stages, calls, counts, deci


def _states(stage):
    s = stage.fused_state()
    return s if isinstance(s, tuple) else (s,)


def _assert_identical(sc, sink_every=None):
    r1, s1, fused, c1, d1 = _run(sc, True, sink_every)
    r0, s0, per_stage, c0, d0 = _run(sc, False, sink_every)
    assert len(fused) == len(per_stage)
    for j, (a, b) in enumerate(zip(fused, per_stage)):
        assert _same(a, b), f"sink call {j} differs: fused {a} vs per-stage {b}"
    assert c1 == c0
    if sink_every:
        assert d1.produced == d0.produced and d1.meant == d0.meant
    p1, p0 = s1[0].plant, s0[0].plant
    assert p1.truth() == p0.truth() and p1.measure() == p0.measure()
    assert p1.motor.n_events == p0.motor.n_events
    assert p1.rng.bit_generator.state == p0.rng.bit_generator.state
    for a, b in zip(s1, s0):
        if hasattr(a, "fused_state"):
            for x, y in zip(_states(a), _states(b)):
                assert np.array_equal(x, y, equal_nan=True), a.name
    assert s1[1].estimate == s0[1].estimate
    return r1, s1, fused


def test_im_speed_step_fused_equals_per_stage():
    sc = scenarios.make("im_speed_step", duration=0.3)
    assert ComposedRun(sc.stages()).fused
    r, stages, calls = _assert_identical(sc)
    assert r.fused_note is None
    w = [v["z"] for k, t, v in calls if k == "current_reference"]
    assert w[-1] > 5.0                           # the ramp has started: the loop did run


def test_im_protection_meter_trip_fused_equals_per_stage():
    """A low meter threshold trips the (non-latching) energy meter inside the compiled loop."""
    sc = _with(scenarios.make("im_protection", duration=0.56), "supervisor", E_threshold=2.0)
    r, _, calls = _assert_identical(sc)
    assert r.fused_note is None
    words = [v["status"][0]["message"] for k, t, v in calls if k == "protection_status"]
    assert any(w.startswith("energy meter tripped") for w in words), words


def test_im_protection_latched_trip_is_handed_over():
    sc = _with(scenarios.make("im_protection", duration=0.4), "supervisor", omega_max=20.0)
    r, stages, calls = _assert_identical(sc)
    assert "supervisor latched" in r.fused_note
    last = [v for k, t, v in calls if k == "protection_status"][-1]["status"][0]
    assert last["values"]["tripped_by"] == "overspeed" and last["level"] == 2
    assert stages[0].plant.truth().blocked       # the per-stage loop ran the blocked plant


@pytest.mark.parametrize("thermal_model", [True, False])
def test_im_steady_state_scaled_fused_equals_per_stage(thermal_model):
    """Time-scaled thermal run: the plant's (1 ms) and the estimator's (10 ms) thermal steps
    inside the compiled loop; the estimate moves."""
    sc = scenarios.make("im_steady_state", thermal_model=thermal_model, thermal_time_scale=100.0,
                        duration=0.35)
    r, stages, calls = _assert_identical(sc)
    est = [v["x"] for k, t, v in calls if k == "im_parameter_estimate"]
    if thermal_model:
        assert est[-1] > est[0]                 # the estimator's stator heats
    else:
        assert est[-1] == est[0]


def test_drawn_bar_shares_are_carried_by_the_fused_loop():
    """The plant stage's ``deep_bar_params`` (the benchmark's drawn deep-bar size) reach the
    compiled period: the fused run equals the per-stage one, and differs from the default."""
    sc = scenarios.make("im_speed_step", duration=0.3)
    sc2 = _with(sc, "plant", deep_bar_params='{"share_R": 0.45, "share_L": 0.35}')
    r, stages, calls = _assert_identical(sc2)
    assert r.fused_note is None and stages[0].fused_params()["dbp"][5] == 0.45
    _, _, calls0 = _run(sc, True)[:3]
    i = [v["x"] for k, t, v in calls if k == "phase_currents"]
    i0 = [v["x"] for k, t, v in calls0 if k == "phase_currents"]
    assert len(i) == len(i0) and i != i0


def test_decimated_bag_equals_per_stage_and_counts_everything():
    sc = _with(scenarios.make("im_protection", duration=0.5), "supervisor", E_threshold=0.5)
    r, _, calls = _assert_identical(sc, sink_every=7)
    stamps = {t for k, t, v in calls if k == "shaft"}
    assert stamps and all(t % (7 * r.dt_ns) == 0 for t in stamps)
    assert any(k == "protection_status" for k, t, v in calls)


def test_chunk_boundaries_do_not_change_the_samples(monkeypatch):
    from drive_rig import fused

    sc = scenarios.make("im_speed_step", duration=0.05)
    _, _, per_stage, _, _ = _run(sc, False)
    monkeypatch.setattr(fused, "CHUNK", 97)        # many chunks, noise blocks split across them
    seen = []
    run = ComposedRun(sc.stages())
    calls = []
    run.run(sc.duration, sink=lambda key, t, v: calls.append((key, t, v)),
            progress=lambda k, n: seen.append((k, n)))
    assert _same(calls, per_stage)
    assert len(seen) > 2 and seen[-1] == (250, 250)


def test_unsupported_controller_falls_back_and_says_why():
    sc = _with(scenarios.make("im_speed_step", duration=0.01), "controller", prbs_amplitude=0.1)
    run = ComposedRun(sc.stages())
    assert not run.fused and "PRBS" in run.fused_reason
    assert run.run(sc.duration)["shaft"] == 51


def test_thermal_and_deep_bar_kernels_equal_the_classes():
    """The plant and the estimator call drive_plant.im_kernels; the classes of thermal.py
    and deep_bar.py give the same bits."""
    P = load_machine("aeg_eam90sy4").parameters
    tp = ThermalParams(C_s=36.0, C_r=9.0)
    net = ThermalNetwork(tp, P.Rs, P.Rr)
    tq = imk.thermal_parameters(tp, P.Rs, P.Rr)
    ts, tr = net.theta_s, net.theta_r
    rng = np.random.default_rng(2)
    for _ in range(200):
        u = rng.uniform(0.0, 30.0, 2).tolist() + rng.uniform(-400.0, 400.0, 3).tolist()
        h = float(rng.choice([1e-3, 0.1, 1.0, 50.0]))
        net.step(h, *u, 25.0)
        ts, tr = imk.thermal_step(ts, tr, h, *u, 25.0, tq)
        assert (ts, tr) == (net.theta_s, net.theta_r)
    rotor = DeepBarRotor(P.Rr, P.Llr)
    dbp = imk.deep_bar_parameters(rotor)
    for f in (0.0, 0.3, 2.0, 17.0, -40.0, 99.0):
        for theta in (20.0, 75.5, 140.0):
            assert imk.deep_bar_rotor(f, theta, dbp, rotor._R_arr, rotor._L_arr) == rotor(f, theta)
    assert math.isnan(imk.thermal_step(20.0, 20.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0,
                                       np.zeros(len(imk.THERMAL_FIELDS)))[0])


def test_plant_normals_are_the_per_sample_sequence():
    """The fused loop's ADC normals in blocks = what three ADCs draw sample by sample."""
    sc = scenarios.make("im_speed_step")
    a, b = sc.stages()[0].plant, sc.stages()[0].plant
    one_by_one = np.array([a._normals() for _ in range(2500)])
    in_blocks = np.concatenate([b.normals(n) for n in (1, 1023, 37, 1439)])
    assert np.array_equal(one_by_one, in_blocks)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
