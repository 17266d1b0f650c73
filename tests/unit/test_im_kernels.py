"""Compiled IM kernels (drive_plant.im_kernels) and the recording decimation of long composed runs."""

import math

import numpy as np
import pytest
import yaml

from drive_core.errors import ParameterError, RigError
from drive_core.machines import load_machine
from drive_plant.deep_bar import DeepBarRotor, ladder_impedance
from drive_plant.im_kernels import ladder_bar
from drive_plant.induction_motor import InductionMotor
from drive_rig import scenarios
from drive_rig.bagio import read_bag
from drive_rig.composed import DecimatedSink


def test_ladder_kernel_matches_the_vectorised_ladder():
    rotor = DeepBarRotor(1.0, 1e-3)
    f = np.array([0.5, 2.0, 10.0, 50.0, 100.0])
    Z = ladder_impedance(rotor.ladder, f)
    for fk, zk in zip(f, Z):
        R, L = ladder_bar(float(fk), 1.0, rotor._R_arr, rotor._L_arr)
        assert R == pytest.approx(zk.real, rel=1e-12)
        assert L == pytest.approx(zk.imag / (2.0 * math.pi * fk), rel=1e-12)


def test_compiled_integrator_sticks_at_rest_and_breaks_away():
    P = load_machine("aeg_eam90sy4").parameters
    m = InductionMotor(P)
    # no voltage, a load torque below breakaway: exactly at rest, no event chattering
    m.advance(1e-3, 0.0, 0.0, 0.5 * P.T_breakaway, substeps=5)
    assert m.omega_m == 0.0 and m.theta_m == 0.0
    # a load torque above breakaway drives the shaft backwards from rest
    m.advance(1e-3, 0.0, 0.0, 2.0 * P.T_breakaway + 1.0, substeps=5)
    assert m.omega_m < 0.0 and m.n_events == 0
    # coasting from a small speed against friction: the speed reaches zero (an event) and
    # then stays exactly at rest
    m = InductionMotor(P, omega_m=0.5)
    m.advance(0.5, 0.0, 0.0, 0.5 * P.T_breakaway, substeps=200)
    assert m.omega_m == 0.0 and m.n_events >= 1 and m.theta_m > 0.0


def test_decimated_sink_keeps_every_nth_period_and_all_events():
    got = []
    sink = DecimatedSink(lambda k, t, v: got.append((k, t)), dt_ns=100, every=3)
    for k in range(10):
        sink("shaft", k * 100, {})
        if k in (1, 5):
            sink("protection_status", k * 100, {})
    assert [t for key, t in got if key == "shaft"] == [0, 300, 600, 900]
    assert [t for key, t in got if key == "protection_status"] == [100, 500]
    assert sink.produced["shaft"] == 10 and sink.meant["shaft"] == 4
    ok, rep = sink.report({"/rig/plant/shaft": 4, "/rig/protection/status": 2})
    assert ok and rep["record_every"] == 3 and rep["produced"]["/rig/plant/shaft"] == 10
    ok, rep = sink.report({"/rig/plant/shaft": 3, "/rig/protection/status": 2})
    assert not ok and rep["topics"]["/rig/plant/shaft"]["lost"] == 1
    with pytest.raises(RigError, match="record_every"):
        DecimatedSink(got.append, 100, 0)


def test_im_steady_state_record_every():
    assert scenarios.make("im_steady_state").record_every == 500           # 4000 s: every 100 ms
    assert scenarios.make("im_steady_state", duration=40.0).record_every == 1
    assert scenarios.make("im_steady_state", record_every=7).record_every == 7
    assert scenarios.make("im_steady_state", record_every=7).describe()["record_every"] == 7
    with pytest.raises(ParameterError, match="record_every"):
        scenarios.make("im_steady_state", record_every=-1)


def test_composed_run_records_decimated_and_reports_it(tmp_path):
    from drive_rig.experiment import run_composed

    sc = scenarios.make("im_steady_state", duration=0.02, record_every=10)
    counts, text = run_composed(sc, tmp_path / "bag")
    assert counts["shaft"] == 101                       # the run produced every period (t_0 .. t_100)
    rec = read_bag(tmp_path / "bag")
    t = rec.topic("shaft").t
    assert len(t) == 11 and np.allclose(np.diff(t), 10 * 2e-4)
    assert "complete" in text and "every 10 periods" in text
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    report = yaml.safe_load(meta["rosbag2_bagfile_information"]["custom_data"]["rig.recording"])
    assert report["record_every"] == 10 and report["lost_total"] == 0


def _hexagon_python(u_d, u_q, theta, V_dc):
    """The pre-compilation Python source of irfoc.limit_voltage_hexagon (the reference)."""
    from drive_control.irfoc import line_voltages

    c, s = math.cos(theta), math.sin(theta)
    a, b = line_voltages(c, s), line_voltages(-s, c)
    limited = False
    a_max = max(abs(x) for x in a)
    if abs(u_d) * a_max > V_dc:
        u_d, limited = math.copysign(V_dc / a_max, u_d), True
    lo, hi = -math.inf, math.inf
    for ai, bi in zip(a, b):
        if abs(bi) < 1e-12:
            continue
        s1, s2 = (-V_dc - u_d * ai) / bi, (V_dc - u_d * ai) / bi
        if s1 > s2:
            s1, s2 = s2, s1
        lo, hi = max(lo, s1), min(hi, s2)
    if u_q > hi:
        u_q, limited = hi, True
    elif u_q < lo:
        u_q, limited = lo, True
    return u_d, u_q, limited


def test_hexagon_kernel_is_bit_exact_with_the_python_source():
    from drive_control.irfoc import limit_voltage_hexagon

    rng = np.random.default_rng(3)
    n_limited = 0
    for _ in range(400):
        ud, uq = rng.uniform(-700.0, 700.0, 2)
        th = rng.uniform(-4.0, 4.0)
        got = limit_voltage_hexagon(ud, uq, th, 556.0)
        assert got == _hexagon_python(ud, uq, th, 556.0)
        n_limited += got[2]
    assert 50 < n_limited < 400          # both branches exercised
