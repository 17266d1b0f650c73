"""V/f control with automatic boost and dead-time compensation (seed 001 §9.2.2, Fig. 9-9)."""

import cmath
import math

import numpy as np
import pytest

from drive_control.vf_control import (VfConfig, VfController, dead_time_compensation,
                                      dead_time_voltage_error)
from drive_core.errors import InputError, ParameterError
from drive_plant.im_plant import ThreePhaseInverter, clarke
from drive_rig.im_identification_figures import rig_spec, vf_config, vf_torque_sweep

SPEC = rig_spec()                                   # dead time 2 us + 1 V device drop
IDEAL = rig_spec(dead_time=0.0, V_device=0.0)
V_N = 400 * math.sqrt(2 / 3)


def test_dead_time_error_is_the_plants_and_the_feed_forward_cancels_it():
    dv = dead_time_voltage_error(SPEC.converter)
    c = SPEC.converter
    assert dv == pytest.approx(c.dead_time * c.f_pwm * c.V_dc + c.V_device)   # 12.1 V per leg
    inv = ThreePhaseInverter(SPEC.converter)
    rng = np.random.default_rng(0)
    for _ in range(50):
        v_ref = tuple(rng.uniform(-80, 80, 3))
        ia, ib = rng.uniform(-3, 3, 2)
        i = (ia, ib, -ia - ib)                     # a star machine: the currents sum to zero
        comp = dead_time_compensation(i, dv)
        assert comp == tuple(dv if x > 0 else -dv for x in i)
        with_comp = inv.applied_vector(tuple(v + d for v, d in zip(v_ref, comp)), i)
        assert with_comp == pytest.approx(clarke(*v_ref), abs=1e-9)
        without = inv.applied_vector(v_ref, i)
        assert abs(complex(*without) - complex(*clarke(*v_ref))) > 0.5 * dv
    assert dead_time_compensation((0.0, 1.0, -1.0), dv)[0] == 0.0


def test_vf_law_fixed_and_automatic_boost():
    dt = 1e-4
    w = 2 * math.pi * 10.0
    plain = VfController(VfConfig(V_n=V_N, f_n=50.0), dt)
    v = plain.step(w, (0.0, 0.0, 0.0))
    assert abs(complex(*clarke(*v))) == pytest.approx(V_N / 5)
    # the vector leads the reference angle by 90 degrees (v = j omega psi_n e^{j theta})
    assert cmath.phase(complex(*clarke(*v))) == pytest.approx(math.pi / 2 + 0.5 * w * dt)
    fixed = VfController(VfConfig(V_n=V_N, f_n=50.0, boost="fixed", V_0=20.0), dt)
    assert fixed.amplitude(0.0) == 20.0 and fixed.amplitude(2 * math.pi * 50) == pytest.approx(V_N)
    # IR boost: with a steady in-phase current I the amplitude rises by Rs I; with a
    # quadrature current the stator drop is added as a vector: |v - Rs i| = omega psi_n
    Rs = 7.5
    ir = VfController(VfConfig(V_n=V_N, f_n=50.0, boost="ir", Rs=Rs, omega_f=1e4), dt)
    for k in range(200):
        th = ir.theta
        i_s = 2.0 * 1j * cmath.exp(1j * th) * cmath.exp(-0.6j)     # lags the voltage by 0.6 rad
        ia, ib = i_s.real, i_s.imag
        v = ir.step(w, (ia, -0.5 * ia + 0.5 * math.sqrt(3) * ib, -0.5 * ia - 0.5 * math.sqrt(3) * ib))
    vs = complex(*clarke(*v))
    i_mid = 2.0 * 1j * cmath.exp(1j * (th + 0.5 * w * dt)) * cmath.exp(-0.6j)
    assert abs(vs - Rs * i_mid) == pytest.approx(w * V_N / (2 * math.pi * 50), rel=1e-3)


def test_low_speed_torque_before_and_after_compensation():
    """Fig. 9-9 at 60 r/min, 2 Hz slip, dead time on: plain V/f keeps 5 % of the torque, the
    boost alone 23 %, boost with the dead-time feed-forward the constant-flux torque."""
    ref = vf_torque_sweep(IDEAL, vf_config(IDEAL, "boost"), [60.0], 2.0, t_first=1.5)[0]
    T = {case: vf_torque_sweep(SPEC, vf_config(SPEC, case), [60.0], 2.0, t_first=1.5)[0]
         for case in ("plain", "boost", "boost+dtc")}
    assert T["plain"] < 0.1 * ref
    assert T["plain"] < T["boost"] < 0.4 * ref
    assert T["boost+dtc"] == pytest.approx(ref, rel=0.02)


def test_the_dead_time_loss_shrinks_with_speed():
    """At 900 r/min (32 Hz, 210 V) the uncompensated dead time still costs about 10 % of the
    torque (its fundamental, ~15 V, against a larger voltage), at 60 r/min three quarters."""
    T = {case: vf_torque_sweep(SPEC, vf_config(SPEC, case), [900.0], 2.0, t_first=1.5)[0]
         for case in ("boost", "boost+dtc")}
    assert 0.8 < T["boost"] / T["boost+dtc"] < 0.97


def test_bad_configuration_and_input_are_refused():
    with pytest.raises(ParameterError, match="boost"):
        VfConfig(V_n=V_N, f_n=50.0, boost="auto")
    with pytest.raises(ParameterError, match="Rs"):
        VfConfig(V_n=V_N, f_n=50.0, boost="ir")
    with pytest.raises(ParameterError, match="dv_error"):
        VfConfig(V_n=V_N, f_n=50.0, dead_time_compensation=True)
    with pytest.raises(ParameterError, match="dt"):
        VfController(VfConfig(V_n=V_N, f_n=50.0), 0.0)
    ctl = VfController(VfConfig(V_n=V_N, f_n=50.0), 1e-4)
    with pytest.raises(InputError, match="non-finite"):
        ctl.step(float("nan"), (0.0, 0.0, 0.0))
    with pytest.raises(InputError):
        ctl.step(1.0, (0.0, 0.0))
