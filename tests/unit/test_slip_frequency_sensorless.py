"""Slip-frequency sensorless control of the induction motor (seed 001 §9.3.2, eqs. (9.24)-(9.25))."""

import math

import numpy as np
import pytest

from drive_control.slip_frequency_sensorless import (SlipFrequencyEstimator,
                                                     SlipFrequencySensorlessDrive)
from drive_control.vf_control import VfController
from drive_core.errors import InputError, ParameterError
from drive_plant.im_plant import ThreePhaseInverter, clarke, inverse_clarke
from drive_plant.induction_motor import InductionMotor
from drive_rig.im_identification_figures import rig_spec, slip_drive_speeds, vf_config

SPEC = rig_spec()
P = SPEC.parameters
W_RATED = 1500 * math.pi / 30


def _estimate_on_vf_supply(Rr_factor, loads, f=20.0, dt=2e-4, t_first=1.0, t_load=0.6):
    """The estimator beside an open-loop V/f drive (IR boost, dead-time feed-forward) at ``f``;
    per load the mean true and estimated electrical speed and the true slip [rad/s]."""
    ctl = VfController(vf_config(SPEC, "boost+dtc"), dt)
    est = SlipFrequencyEstimator(P, dt)
    motor = InductionMotor(P)
    inv = ThreePhaseInverter(SPEC.converter, overmodulation=True)
    w_s = 2 * math.pi * f
    v_app, w_prev = (0.0, 0.0, 0.0), 0.0
    out = []
    for j, T_L in enumerate([0.0, *loads]):
        n = round((t_first if j == 0 else t_load) / dt)
        acc = np.zeros(2)
        for k in range(n):
            w = min(w_s, 2 * math.pi * 60.0 * k * dt) if j == 0 else w_s
            isa, isb, _, _ = motor.currents()
            i = inverse_clarke(isa, isb)
            est.step(ctl.theta, w_prev, complex(isa, isb), complex(*clarke(*v_app)))
            va, vb = inv.applied_vector(ctl.step(w, i), i)
            w_prev, v_app = w, inverse_clarke(va, vb)
            motor.advance(dt, va, vb, T_L, Rr=Rr_factor * P.Rr, substeps=2)
            if k >= n - 500:
                acc += (P.p * motor.omega_m, est.omega_r)
        if j:
            acc /= 500
            out.append((acc[0], acc[1], w_s - acc[0]))
    return np.array(out)


def test_speed_estimate_against_load_tuned_and_detuned():
    """(9.25) with the slip of (9.24): exact with the nominal rotor resistance; with the true
    Rr 30 % above the drive's the slip is under-estimated by 1 - 1/1.3 = 23 %, so the speed is
    over-estimated by that share of the slip, growing with the load."""
    tuned = _estimate_on_vf_supply(1.0, [2.0, 5.0])
    for w, w_hat, slip in tuned:
        assert abs(w_hat - w) < 0.01 * slip + 0.02
    detuned = _estimate_on_vf_supply(1.3, [2.0, 5.0])
    err = detuned[:, 1] - detuned[:, 0]
    assert err == pytest.approx((1 - 1 / 1.3) * detuned[:, 2], rel=0.1)
    assert err[1] > 2 * err[0] > 0


def test_closed_loop_speed_accuracy_tuned():
    w, w_hat, T_e = slip_drive_speeds(SPEC, 600.0, [4.0], t_start=1.0, t_load=1.0, substeps=2)
    assert abs(w[0] - 600 * math.pi / 30) < 1e-3 * W_RATED        # 0.1 % of rated speed
    assert w_hat[0] == pytest.approx(600 * math.pi / 30, abs=0.02)  # the estimate is the command
    assert T_e[0] == pytest.approx(4.0 + P.B * w[0] + P.T_coulomb, abs=0.05)


def test_closed_loop_speed_accuracy_detuned():
    """True Rr 30 % high: the drive runs slow by the missing slip, 0.6 % of rated at 4 N m."""
    w, w_hat, _ = slip_drive_speeds(SPEC, 600.0, [4.0], Rr_factor=1.3, t_start=1.0, t_load=1.0,
                                    substeps=2)
    err = (w[0] - 600 * math.pi / 30) / W_RATED
    assert -0.009 < err < -0.004
    assert w_hat[0] == pytest.approx(600 * math.pi / 30, abs=0.02)


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="omega_f"):
        SlipFrequencyEstimator(P, 1e-4, omega_f=0.0)
    with pytest.raises(ParameterError, match="InductionMachineParams"):
        SlipFrequencyEstimator(SPEC, 1e-4)
    with pytest.raises(ParameterError, match="accel"):
        SlipFrequencySensorlessDrive(P, vf_config(SPEC, "boost+dtc"), 1e-4, accel=-1.0)
    est = SlipFrequencyEstimator(P, 1e-4)
    with pytest.raises(InputError, match="non-finite"):
        est.step(0.0, 10.0, complex(float("nan"), 0), 0j)
    drive = SlipFrequencySensorlessDrive(P, vf_config(SPEC, "boost+dtc"), 1e-4)
    with pytest.raises(InputError, match="omega_m_ref"):
        drive.step(float("inf"), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(InputError):
        drive.step(10.0, (0.0, 0.0), (0.0, 0.0, 0.0))
