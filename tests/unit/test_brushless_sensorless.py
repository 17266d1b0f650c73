"""Voltage-model (seed 001 eqs. (9.16)-(9.18)) and current-model (eqs. (9.19)-(9.23)) angle
and speed estimators on the rig's PMSM core (Grcar machine with its flux harmonics), driven by
the rig's FOC on the true angle (the estimators run open loop beside it)."""

import math

import numpy as np
import pytest

from drive_control.pmsm_foc import PMSMFOCConfig, PMSMFOCController
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_core.pmsm_params import grcar_pmac_extras
from drive_core.transforms import clarke
from drive_core.machines import rated_current_amplitude
from drive_estimators.brushless_sensorless import (CurrentModelAngleEstimator, CurrentModelGains,
                                                   VoltageModelAngleEstimator, current_model_design, emf_estimate,
                                                   wrap)
from drive_plant.pmsm import PMSMMotor

P = load_machine("grcar_pmac").parameters
DT = 1e-4
KT = 1.5 * P.p * P.psi_pm


def _run(estimators, T, omega_m=0.0, i_q=8.0, theta_m0=0.0, ramp=None, noise=0.01, seed=0, step=None,
         i_max=40.0):
    """Run the core; every period feed the estimators the stationary-frame current samples and
    the held voltage. ``ramp = (t1, speed)``: speed control 0 -> speed over [0, t1] with the
    machine's own inertia; ``step = speed``: speed control from ``omega_m`` stepped to
    ``speed`` at t = 0 (machine inertia, speed PI limited to ``i_max``); else torque control
    at constant speed (large inertia).
    Returns arrays t, true theta_e, true omega_m, and [period, estimator, (theta, omega)]."""
    params = P if ramp or step is not None else P.replace(J=1e3)
    m = PMSMMotor(params, grcar_pmac_extras(), omega_m=omega_m, theta_m=theta_m0,
                  i_q=0.0 if ramp or step is not None else i_q)
    foc = PMSMFOCController(P, PMSMFOCConfig.for_machine(P, V_dc=300.0, i_max=i_max))
    rng = np.random.default_rng(seed)

    def sample():
        return [x + noise * rng.standard_normal() for x in m.phase_currents()]

    cur = sample()
    t, th, w, est = [], [], [], []
    for k in range(int(round(T / DT))):
        i0 = clarke(*cur)
        if ramp or step is not None:
            w_ref = step if step is not None else ramp[1] * min(1.0, k * DT / ramp[0])
            c = foc.compute_output(w_ref, *cur, m.theta_m, m.omega_m, DT)
        else:
            c = foc.compute_output(0.0, *cur, m.theta_m, m.omega_m, DT, torque_ref=KT * i_q)
        foc.update(DT)
        va, vb = clarke(c.v_a, c.v_b, c.v_c)
        m.step(DT, va, vb, 0.0, frame="ab")
        cur = sample()
        i1 = clarke(*cur)
        est.append([e.step(i0, i1, (va, vb)) for e in estimators])
        t.append((k + 1) * DT)
        th.append(m.theta_e)
        w.append(m.omega_m)
    return np.array(t), np.array(th), np.array(w), np.array(est)


def _pair(**kw):
    return [VoltageModelAngleEstimator(P, DT, **kw), CurrentModelAngleEstimator(P, DT, **kw)]


def _angle_error(th, est, j):
    return np.array([wrap(a - b) for a, b in zip(est[:, j, 0], th)])


def test_emf_estimate_of_the_ideal_machine_is_the_back_emf():
    # steady state, rotor frame (i_d, i_q) = (0, 5) at theta = 0.3, omega_e = 400
    w, th, i_q = 400.0, 0.3, 5.0
    i = (-math.sin(th) * i_q, math.cos(th) * i_q)
    e_true = (-w * P.psi_pm * math.sin(th), w * P.psi_pm * math.cos(th))
    v = (P.R * i[0] + e_true[0], P.R * i[1] + e_true[1])
    assert emf_estimate(DT, i, i, v, P.R, P.Lq) == pytest.approx(e_true, rel=1e-12)


@pytest.mark.parametrize("j,name", [(0, "voltage model"), (1, "current model")])
def test_locks_from_a_one_radian_error_at_constant_speed(j, name):
    t, th, w, est = _run(_pair(), 0.15, omega_m=100.0, theta_m0=0.25)   # theta_e 1 rad ahead of 0
    err = _angle_error(th, est, j)
    assert np.max(np.abs(err[:10])) > 0.1         # it starts unlocked
    tail = err[t > 0.1]
    assert np.max(np.abs(tail)) < 0.03, name      # harmonics + noise: a few 10 mrad at most
    assert np.mean(est[t > 0.1, j, 1]) / P.p == pytest.approx(100.0, rel=0.005)


def test_angle_error_grows_as_the_speed_falls():
    """Both estimators read the back-EMF: its size falls with speed, the noise does not
    (started at the true speed and angle: the steady-state spread)."""
    spread = {}
    for w in (10.0, 40.0, 160.0):
        t, th, _, est = _run(_pair(omega0=P.p * w), 0.1, omega_m=w)
        spread[w] = [float(np.std(_angle_error(th, est, j)[t > 0.05])) for j in (0, 1)]
    for j in (0, 1):
        assert spread[10.0][j] > 2.0 * spread[40.0][j] > 2.0 * spread[160.0][j], spread
        assert spread[10.0][j] < 0.01, spread


def test_inductance_error_tilts_the_angle():
    """L 25 % high: the EMF estimate turns by atan(w dL i_q / (w Ke)) at any speed (voltage
    model exactly; the current model's one-step prediction, which scales the whole voltage by
    1/L, a little less: 0.049 and 0.047 rad for 0.052)."""
    dL = 0.25 * P.Lq
    expect = math.atan(dL * 10.0 / P.psi_pm)
    for w in (50.0, 150.0):
        t, th, _, est = _run(_pair(L=P.Lq + dL, omega0=P.p * w), 0.08, omega_m=w, i_q=10.0, noise=0.0)
        vm = float(np.mean(_angle_error(th, est, 0)[t > 0.05]))
        assert vm == pytest.approx(-expect, rel=0.02), (w, vm, expect)
        cm = float(np.mean(_angle_error(th, est, 1)[t > 0.05]))
        assert cm == pytest.approx(-expect, rel=0.15), (w, cm, expect)


def test_start_up_from_standstill_with_an_unknown_angle():
    """Speed ramp 0 -> 100 rad/s in 0.2 s on the encoder FOC, rotor at theta_e = 1.5 rad, the
    estimators at 0: nothing is seen at standstill, both lock within the first 15 rad/s; under
    the ramp's acceleration a_e = 2000 rad/s^2 the angle lags by a_e / omega_n^2 (voltage
    model, type-2 loop) and a_e / (K_omega K_theta) (current model), and recovers after it."""
    ests = _pair()
    t, th, w, est = _run(ests, 0.3, theta_m0=1.5 / P.p, ramp=(0.2, 100.0))
    a_e = P.p * 100.0 / 0.2
    lag = (a_e / ests[0].K_i, a_e / (ests[1].K_omega * ests[1].K_theta))
    ramp = (t > 0.1) & (t < 0.19)
    for j in (0, 1):
        err = _angle_error(th, est, j)
        assert abs(err[0]) > 1.4                          # no information at standstill
        assert np.max(np.abs(err[t > 0.27])) < 0.02        # locked at speed
        assert float(np.mean(err[ramp])) == pytest.approx(-lag[j], rel=0.15)
        bad = np.nonzero(np.abs(err) > 0.3)[0]
        assert w[bad[-1]] < 15.0, (j, w[bad[-1]])


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="omega_n"):
        VoltageModelAngleEstimator(P, DT, omega_n=0.0)
    with pytest.raises(ParameterError, match="K_omega"):
        CurrentModelAngleEstimator(P, DT, K_omega=2.0e4)
    with pytest.raises(ParameterError, match="theta0"):
        CurrentModelAngleEstimator(P, DT, theta0=math.inf)
    with pytest.raises(InputError, match="v_mean"):
        VoltageModelAngleEstimator(P, DT).step((0.0, 0.0), (0.0, 0.0), (math.nan, 0.0))


def test_sensorless_stage_uses_no_shaft_and_refuses_bad_parameters():
    from drive_estimators.brushless_sensorless_stage import BrushlessSensorlessStage

    with pytest.raises(ParameterError, match="direction"):
        BrushlessSensorlessStage({"direction": 0})
    with pytest.raises(ParameterError, match="Ke_factor"):
        BrushlessSensorlessStage({"Ke_factor": -1.0})
    st = BrushlessSensorlessStage({"theta0": 0.7})
    assert [i.key for i in st.inputs_used()] == ["phase_currents", "phase_voltages"]
    out = st.step(0, 0, {"phase_currents": {"x": 0.0, "y": 0.0, "z": 0.0},
                         "phase_voltages": {"x": 0.0, "y": 0.0, "z": 0.0}})
    assert out["sensorless_voltage_model"]["x"] == 0.7 and out["sensorless_current_model"]["x"] == 0.7
    bad = {"x": math.nan, "y": 0.0, "z": 0.0}
    assert st.step(1, 100_000, {"phase_currents": bad, "phase_voltages": bad}) == {}
    assert "non-finite" in st.faults[-1]


# -- the current model's type-2 speed correction (docs/pmsm.md, sensorless speed control) ---------

I_MAX = 2.0 * rated_current_amplitude(load_machine("grcar_pmac"))      # the FOC's default limit


def test_current_model_design_peaks_where_its_equations_say():
    """current_model_design: double speed pole and angle pole at w_n; under a constant
    acceleration the linearised angle error is a t^2 exp(-w_n t) / 2 (peak 2 e^-2 a / w_n^2 at
    t = 2/w_n), the speed error a t exp(-w_n t) (peak a / (e w_n)); both vanish after."""
    a, d_max = 4.0 * 10_000.0, 0.1
    g = current_model_design(a, d_max)
    w_n = g.K_theta
    assert (g.K_omega, g.K_omega_i) == pytest.approx((2.0 * w_n, w_n * w_n), rel=1e-12)
    t = np.linspace(0.0, 20.0 / w_n, 4001)
    e_w, d = g.linearised_response(t, a)
    assert np.max(d) == pytest.approx(d_max, rel=1e-3)
    assert t[np.argmax(d)] == pytest.approx(2.0 / w_n, rel=0.01)
    assert np.max(e_w) == pytest.approx(a / (math.e * w_n), rel=1e-3) and np.max(e_w) < g.K_theta
    assert abs(d[-1]) < 1e-3 * d_max and abs(e_w[-1]) < 1e-3 * np.max(e_w)
    # the first-order loop of (9.23) (K_omega_i = 0) keeps a / K_omega and a / (K_omega K_theta)
    e1, d1 = CurrentModelGains(200.0, 100.0).linearised_response(np.linspace(0.0, 0.2, 2001), a)
    assert (e1[-1], d1[-1]) == pytest.approx((a / 100.0, a / (100.0 * 200.0)), rel=1e-3)
    with pytest.raises(ParameterError, match="a_max"):
        current_model_design(0.0)
    with pytest.raises(ParameterError, match="angle_error"):
        current_model_design(a, 0.6)


def test_current_limited_step_type2_current_model_holds_the_first_order_one_loses_lock():
    """Speed step 100 -> 250 rad/s on the encoder FOC at its current limit (2 x rated): the
    electrical acceleration p k_t i_max / J = 4.7e4 rad/s^2 for about 14 ms. The estimators
    start locked at 100 rad/s. The designed current model (0.1 rad at that acceleration held)
    follows its linearised loop driven by the recorded acceleration and ends on the speed; the first-order
    tuning of (9.23) (K_omega = 100/s, K_theta = 200/s) is left 2 rad behind (a / (K_omega
    K_theta)) and falls into the false equilibrium w_M ~ w cos D."""
    a_m = KT * I_MAX / P.J
    g = current_model_design(P.p * a_m, 0.1)
    kw = dict(theta0=0.0, omega0=P.p * 100.0)
    ests = [CurrentModelAngleEstimator.with_gains(P, DT, g, **kw), CurrentModelAngleEstimator(P, DT, **kw)]
    t, th, w, est = _run(ests, 0.12, omega_m=100.0, step=250.0, i_max=I_MAX)
    acc = np.diff(w, prepend=100.0) / DT
    limited = acc > 0.9 * a_m                       # the periods at the current limit
    assert 0.005 < np.sum(limited) * DT < 0.02
    typ2, first = _angle_error(th, est, 0), _angle_error(th, est, 1)
    # the linearised loop driven by the recorded acceleration predicts the angle error
    t0 = t - t[0]
    _, d_lin = g.linearised_response(t0, P.p * acc)
    peak = np.max(np.abs(d_lin))
    assert 0.05 < peak < 0.1
    # err = theta_c - theta = -D; the discrete, nonlinear estimator stays a little inside the
    # linearised loop's excursion (0.080 against 0.099 rad)
    assert np.max(np.abs(typ2 + d_lin)) < 0.3 * peak
    assert 0.7 * peak < np.max(np.abs(typ2)) <= peak
    tail = t > 0.08
    assert np.max(np.abs(typ2[tail])) < 0.02
    assert np.mean(est[tail, 0, 1]) / P.p == pytest.approx(np.mean(w[tail]), rel=0.005)
    assert np.max(np.abs(first)) > 1.0
    assert abs(np.mean(est[tail, 1, 1]) / P.p - np.mean(w[tail])) > 50.0      # the speed is lost


def test_current_model_gains_are_checked():
    with pytest.raises(ParameterError, match="K_omega_i"):
        CurrentModelAngleEstimator(P, DT, K_omega_i=-1.0)
    with pytest.raises(ParameterError, match="unstable"):
        CurrentModelAngleEstimator(P, DT, K_omega=100.0, K_omega_i=4.0e8)
    with pytest.raises(ParameterError, match="CurrentModelGains"):
        CurrentModelAngleEstimator.with_gains(P, DT, {"K_theta": 1.0})


def test_sensorless_stage_designs_the_current_model_and_takes_given_gains():
    from drive_estimators.brushless_sensorless_stage import BrushlessSensorlessStage

    st = BrushlessSensorlessStage({})
    g = current_model_design(P.p * KT * I_MAX / P.J, 0.1)
    assert st.cm_gains == g and st.cm.K_omega_i == g.K_omega_i
    assert st.describe()["current_model_gains"]["K_theta"] == g.K_theta
    old = BrushlessSensorlessStage({"cm_gains": '{"K_theta": 200, "K_omega": 100, "K_omega_i": 0}'})
    assert (old.cm.K_theta, old.cm.K_omega, old.cm.K_omega_i) == (200.0, 100.0, 0.0)
    with pytest.raises(ParameterError, match="cm_gains: unknown gain"):
        BrushlessSensorlessStage({"cm_gains": '{"K_w": 1}'})
    with pytest.raises(ParameterError, match="cm_design_acceleration"):
        BrushlessSensorlessStage({"cm_design_acceleration": -1.0})
