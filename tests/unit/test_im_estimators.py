"""Unit tests of the IM parameter estimators (drive_estimators.im_estimators, seed 000 §III, Fig. 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import ALPHA_ALUMINIUM, ALPHA_COPPER, ThermalParams
from drive_core.machines import load_machine
from drive_estimators.im_estimators import (DeepBarEstimator, GlobalEstimator, ParameterUpdate,
                                            ThermalEstimator, equivalent_frequency,
                                            rfoc_thermal_inputs)
from drive_plant.deep_bar import DeepBarRotor
from drive_plant.thermal import ThermalNetwork

P = load_machine("aeg_eam90sy4").parameters
RPM = math.pi / 30.0
W_M = 1000.0 * RPM
I_D, I_Q, IMR = 2.2, 2.5, 2.2          # magnetised, ~0.75 rated torque


def slip(i_q=I_Q, imr=IMR, Rr=P.Rr, Lr=P.Lr):
    return i_q * Rr / (Lr * imr)       # (1d), rad/s electrical


def rfoc(w_m=W_M, i_q=I_Q):
    """Steady RFOC variables (i_d, i_q, imr, omega_mr, omega_m) at w_m."""
    return I_D, i_q, IMR, P.p * w_m + slip(i_q), w_m


def test_rfoc_conversion_to_thermal_inputs():
    i_d, i_q, imr, w_mr, w_m = rfoc()
    is_sq, ir_sq, w_s, w_r = rfoc_thermal_inputs(P, i_d, i_q, imr, w_mr, w_m)
    assert is_sq == pytest.approx(i_d ** 2 + i_q ** 2)
    # steady state (imr = i_d): the rotor current is the i_q-derived (Lm/Lr) i_q
    assert ir_sq == pytest.approx((P.Lm / P.Lr * i_q) ** 2)
    assert w_s == w_mr and w_r == pytest.approx(slip())
    # transient: i_r = (psi_r - Lm i_s)/Lr with psi_r = Lm imr on d
    _, ir_sq2, _, _ = rfoc_thermal_inputs(P, 3.0, 1.0, 2.0, 0.0, 0.0)
    assert ir_sq2 == pytest.approx((P.Lm / P.Lr) ** 2 * ((2.0 - 3.0) ** 2 + 1.0))
    # loss-equivalent frequency
    th = ThermalParams()
    w = equivalent_frequency(th.k_Hs, th.k_Fs, th.k_Hs * 300.0 + th.k_Fs * 300.0 ** 2)
    assert w == pytest.approx(300.0, rel=1e-12)
    assert equivalent_frequency(th.k_Hs, th.k_Fs, 0.0) == 0.0
    assert equivalent_frequency(0.5, 0.0, 2.0) == 4.0


def test_temperatures_rise_and_approach_the_network_steady_state():
    est = ThermalEstimator(P, period=10.0)
    x = rfoc()
    ss = est.steady_state(*x)
    # the same steady state as the plant's network fed the converted inputs
    net = ThermalNetwork(ThermalParams(), P.Rs, P.Rr)
    is_sq, ir_sq, w_s, w_r = rfoc_thermal_inputs(P, *x)
    assert ss == pytest.approx(net.steady_state(net.inputs(is_sq, ir_sq, w_s, w_r, x[4])), rel=1e-12)
    assert ss[0] > 60.0 and ss[1] > 60.0
    temps = []
    for k in range(40000):                      # 1 s electrical calls, 10 s thermal step
        stepped = est.step(1.0, *x)
        assert stepped == ((k + 1) % 10 == 0)
        if stepped:
            temps.append((est.theta_s, est.theta_r))
            net.step(10.0, is_sq, ir_sq, w_s, w_r, x[4])
            # the averaging of constant inputs is exact: same as the network at 10 s
            assert (est.theta_s, est.theta_r) == pytest.approx((net.theta_s, net.theta_r), rel=1e-12)
    a = np.array(temps)
    assert np.all(np.diff(a[:, 0]) > 0.0) and np.all(np.diff(a[:, 1]) > 0.0)   # heating
    assert a[0, 0] < 25.0
    assert est.theta_s == pytest.approx(ss[0], abs=0.05)
    assert est.theta_r == pytest.approx(ss[1], abs=0.05)
    assert est.steps == 4000


def test_resistances_follow_copper_and_aluminium_laws():
    est = ThermalEstimator(P, period=5.0, theta_s0=20.0, theta_r0=20.0)
    assert (est.Rs, est.Rr) == (P.Rs, P.Rr)
    x = rfoc(i_q=3.5)
    for _ in range(300):
        est.step(10.0, *x)
    th_s, th_r = est.theta_s, est.theta_r
    assert th_s > 80.0 and th_r > 80.0
    assert ALPHA_COPPER == 0.00393 and ALPHA_ALUMINIUM == 0.00403
    assert est.Rs == pytest.approx(P.Rs * (1 + ALPHA_COPPER * (th_s - 20.0)), rel=1e-13)
    assert est.Rr == pytest.approx(P.Rr * (1 + ALPHA_ALUMINIUM * (th_r - 20.0)), rel=1e-13)


def test_slow_thermal_step_with_averaged_losses_matches_fine_step():
    """A 10 s thermal step on inputs averaged over a varying cycle vs a 0.1 s reference."""
    fine = ThermalNetwork(ThermalParams(), P.Rs, P.Rr)
    est = ThermalEstimator(P, period=10.0)
    dt = 0.1
    for k in range(int(3000 / dt)):
        t = k * dt
        # load cycle: 2 s at 1.6x i_q and 1500 r/min, 3 s at light load and 300 r/min
        heavy = (t % 5.0) < 2.0
        x = rfoc(w_m=1500 * RPM if heavy else 300 * RPM, i_q=4.0 if heavy else 0.5)
        fine.step(dt, *rfoc_thermal_inputs(P, *x), x[4])
        est.step(dt, *x)
    print(f"\n3000 s load cycle: estimator (10 s step) {est.theta_s:.3f}/{est.theta_r:.3f} degC, "
          f"fine step {fine.theta_s:.3f}/{fine.theta_r:.3f} degC")
    assert est.theta_s > 50.0
    assert est.theta_s == pytest.approx(fine.theta_s, abs=0.1)   # K, of a ~75 K rise
    assert est.theta_r == pytest.approx(fine.theta_r, abs=0.1)


def test_deep_bar_rr_higher_at_high_slip_frequency():
    db = DeepBarEstimator(P)
    R0, L0 = db(0.0)
    assert R0 == pytest.approx(P.Rr, rel=1e-9) and L0 == pytest.approx(P.Lr, rel=1e-9)
    R3, L3 = db(2 * math.pi * 3.0)          # rated-like slip, 3 Hz
    R50, L50 = db(2 * math.pi * 50.0)       # standstill start, 50 Hz
    assert R0 < R3 < R50 and R50 / R0 > 1.2
    assert L0 > L3 > L50 > P.Lm
    assert db(-2 * math.pi * 50.0) == (R50, L50)          # braking: same
    assert db(2 * math.pi * 1e4) == db(2 * math.pi * 100.0)   # clipped to f_max
    # hot rotor: higher resistance, and it is the plant core's DeepBarRotor
    Rh, Lh = db(2 * math.pi * 3.0, 120.0)
    ref = DeepBarRotor(P.Rr, P.Llr)(3.0, 120.0)
    assert (Rh, Lh) == pytest.approx((ref[0], P.Lm + ref[1]), rel=1e-12)
    assert Rh > R3 * 1.3


def test_global_estimator_combines_thermal_and_deep_bar():
    g = GlobalEstimator(P, thermal_period=10.0)
    x = rfoc(i_q=3.5)
    for _ in range(2000):
        upd = g.step(1.0, *x)
    assert isinstance(upd, ParameterUpdate)
    assert upd.T_stator > 50.0 and upd.T_rotor > 50.0
    # Rs from the stator temperature only; Rr, Lr from the deep bar at the rotor temperature
    assert upd.Rs == pytest.approx(g.thermal.Rs, rel=1e-15)
    Rr, Lr = DeepBarEstimator(P)(x[3] - P.p * x[4], upd.T_rotor)
    assert (upd.Rr, upd.Lr) == pytest.approx((Rr, Lr), rel=1e-12)
    assert upd.Rr > g.thermal.Rr                 # the skin effect adds to the DC resistance
    # thermal only: DC rotor resistance, nominal Lr
    t = GlobalEstimator.from_mode(P, "thermal", thermal_period=10.0)
    for _ in range(2000):
        ut = t.step(1.0, *x)
    assert ut.Rr == pytest.approx(t.thermal.Rr) and ut.Lr == P.Lr
    assert ut.T_stator == pytest.approx(upd.T_stator, abs=0.5)


def test_global_estimator_without_thermal_keeps_rs_rr_constant():
    x = rfoc(i_q=4.0)
    db = GlobalEstimator.from_mode(P, "deep_bar", thermal_period=1.0)
    none = GlobalEstimator.from_mode(P, "none")
    first = db.step(0.5, *x)
    for _ in range(5000):
        u = db.step(0.5, *x)
        n = none.step(0.5, *x)
        assert u == first                        # heavy load for 2500 s: nothing moves
        assert (n.Rs, n.Rr, n.Lr) == (P.Rs, P.Rr, P.Lr)
    assert u.Rs == P.Rs and u.T_stator == 20.0 and u.T_rotor == 20.0
    assert u.Rr == pytest.approx(DeepBarEstimator(P)(slip(4.0), 20.0)[0])
    assert db.mode == "deep_bar" and none.mode == "none"


def test_estimator_errors():
    g = GlobalEstimator(P)
    with pytest.raises(InputError, match="i_q"):
        g.step(1e-4, 0.0, math.nan, 0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="omega_m"):
        GlobalEstimator.from_mode(P, "deep_bar").step(1e-4, 0.0, 0.0, 0.0, 0.0, math.inf)
    with pytest.raises(ParameterError, match="estimator"):
        GlobalEstimator.from_mode(P, "kalman")
    with pytest.raises(ParameterError, match="period"):
        ThermalEstimator(P, period=0.0)
    with pytest.raises(ParameterError, match="InductionMachineParams"):
        DeepBarEstimator(load_machine("festo_emms_as_70").parameters)
