"""Unit tests of seed 003's pulsating-torque reduction: the feedback-linearising torque law
(17)-(18) and the adaptive cogging compensator (20)-(23), alone and as options of the PMSM
FOC core and stage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_control.irfoc import inverse_clarke, inverse_park
from drive_control.pmsm_foc import PMSMFOCConfig, PMSMFOCController
from drive_control.pmsm_foc_stage import PMSMFOCStage
from drive_control.pmsm_torque_control import (CoggingCompensator, FeedbackLinearisingTorqueControl,
                                               emf_flux_q)
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_core.pmsm_params import EMFCoefficients

DT = 1.0e-4
R, L, P_PAIRS, PSI = 0.34, 0.002, 4, 0.0957
C = 1.5 * P_PAIRS
FLUX = EMFCoefficients(0.0, 0.0, PSI, 0.004, 0.002)     # the paper's injection (eq. (24))


def _q_axis(u_law, t_ref, omega_e, periods, i_q0=0.0, n_sub=20):
    """The q axis of the plant (i_d = 0), ``L di_q/dt = u_q - R i_q - omega_e Psi_q(theta_e)``,
    RK4 with the voltage held over each period; returns the true torque c Psi_q i_q at t_k."""
    i_q, th = i_q0, 0.0
    h = DT / n_sub
    T = []
    for _ in range(periods):
        T.append(C * emf_flux_q(FLUX, th)[0] * i_q)
        u = u_law(i_q, th)

        def f(i, a):
            return (u - R * i - omega_e * emf_flux_q(FLUX, a)[0]) / L

        for _ in range(n_sub):
            k1 = f(i_q, th)
            k2 = f(i_q + 0.5 * h * k1, th + 0.5 * h * omega_e)
            k3 = f(i_q + 0.5 * h * k2, th + 0.5 * h * omega_e)
            k4 = f(i_q + h * k3, th + h * omega_e)
            i_q += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            th += h * omega_e
    return np.array(T)


@pytest.mark.parametrize("omega_e", [20.0, 200.0])
def test_feedback_linearising_law_cancels_the_flux_ripple(omega_e):
    """With the true coefficients the torque c Psi_q i_q follows t_ref; a constant i_q (the
    classical controller's ideal) leaves the ripple c i_q (Psi_q6 cos 6theta + Psi_q12 cos 12theta)."""
    t_ref = 1.9
    fl = FeedbackLinearisingTorqueControl(P_PAIRS, L, k_pq=2000.0)
    T = _q_axis(lambda i, th: fl.compute(t_ref, 0.0, i, omega_e, th, FLUX, R, DT).u_q, t_ref, omega_e, 4000)
    steady = T[2000:]
    i_c = t_ref / (C * PSI)
    T_c = C * i_c * np.array([emf_flux_q(FLUX, omega_e * DT * k)[0] for k in range(2000)])
    # Psi_q6 cos 6x + Psi_q12 cos 12x spans +6 mVs (x = 0) to -3 mVs (cos 6x = -1/2)
    assert np.ptp(T_c) == pytest.approx(C * i_c * 0.009, rel=0.02)     # 0.18 N m
    assert abs(steady.mean() - t_ref) < 2e-3
    assert np.ptp(steady) < 0.03 * np.ptp(T_c)
    # the reported current is the one that gives t_ref with the estimated flux
    out = fl.compute(t_ref, 0.0, 3.0, omega_e, 0.1, FLUX, R, DT)
    assert out.i_q_ref == pytest.approx(t_ref / (C * out.Psi_q))
    assert out.t_hat == pytest.approx(C * emf_flux_q(FLUX, 0.1)[0] * 3.0)


def test_torque_error_decays_with_the_time_constant_of_18():
    """(1 + k_dq) de/dt = -k_pq e: a torque step is followed with time constant (1 + k_dq)/k_pq."""
    for k_pq, k_dq in ((2000.0, 0.0), (2000.0, 1.0)):
        fl = FeedbackLinearisingTorqueControl(P_PAIRS, L, k_pq=k_pq, k_dq=k_dq)
        T = _q_axis(lambda i, th: fl.compute(1.0, 0.0, i, 50.0, th, FLUX, R, DT).u_q, 1.0, 50.0, 60)
        tau = (1 + k_dq) / k_pq
        k = int(round(tau / DT))
        # sampled: the error falls by 1 - dt/tau per period, e^-1 after about tau
        assert (1.0 - T[k]) == pytest.approx((1 - DT / tau) ** k, rel=0.02)
        assert (1.0 - T[k]) == pytest.approx(math.exp(-1.0), abs=0.05)
        assert abs(1.0 - T[-1]) < 0.01


def test_feedback_linearising_input_and_parameter_errors():
    fl = FeedbackLinearisingTorqueControl(P_PAIRS, L)
    with pytest.raises(InputError, match="i_q"):
        fl.compute(1.0, 0.0, math.nan, 10.0, 0.0, FLUX, R, DT)
    with pytest.raises(InputError, match="Psi_q6"):
        fl.compute(1.0, 0.0, 1.0, 10.0, 0.0, EMFCoefficients(0, 0, PSI, math.inf, 0), R, DT)
    with pytest.raises(InputError, match="EMFCoefficients"):
        fl.compute(1.0, 0.0, 1.0, 10.0, 0.0, (0, 0, PSI, 0, 0), R, DT)
    with pytest.raises(ParameterError, match="k_pq"):
        FeedbackLinearisingTorqueControl(P_PAIRS, L, k_pq=-1.0)
    with pytest.raises(ParameterError, match="L"):
        FeedbackLinearisingTorqueControl(P_PAIRS, 0.0)
    # a vanished flux estimate is floored: the law stays finite
    out = fl.compute(1.0, 0.0, 1.0, 10.0, 0.0, EMFCoefficients(0, 0, 0, 0, 0), R, DT)
    assert math.isfinite(out.u_q) and out.Psi_q == fl.Psi_min


# ------------------------------------------------------------------------ cogging

J, KT = 0.0016, C * PSI
A1, B2 = 0.19, 0.095           # the rig's cogging (GRCAR_PMAC_EXTRAS): a1 cos 24theta + b2 sin 48theta


def _speed_loop(comp, w_ref, seconds, speed_bw=120.0):
    """Mechanics ``J dw/dt = t_ref + t_c(theta) - T_L`` under the FOC's speed PI (ideal torque
    loop), with ``comp`` (or None) added to the torque reference; returns (t, w, theta)."""
    Kp = J * speed_bw                     # [N m s/rad] (k_t K_pw of PMSMFOCConfig.for_machine)
    Ki = Kp * speed_bw / 4.0
    w, th, I, T_L = w_ref, 0.0, 1.9, 1.9
    out = []
    for k in range(int(seconds / DT)):
        e = w_ref - w
        t_ref = Kp * e + I
        if comp is not None:
            t_ref += comp.compensation(th, w)
            comp.update(DT, w - w_ref, th, w)
        I += Ki * DT * e
        t_c = A1 * math.cos(24 * th) + B2 * math.sin(48 * th)
        w += DT * (t_ref + t_c - T_L) / J
        th += DT * w
        out.append((k * DT, w, th))
    return np.array(out)


def _amp(y, th, k):
    h = np.hanning(len(y))
    return 2 * abs(np.sum(h * (y - y.mean()) * np.exp(-1j * k * th))) / np.sum(h)


def test_cogging_compensator_converges_to_the_cogging_coefficients():
    w_ref = 5.0
    comp = CoggingCompensator.design(J, J * 120.0, J * 120.0 ** 2 / 4, w_ref, tau=0.3)
    base = _speed_loop(None, w_ref, 1.0)
    log = _speed_loop(comp, w_ref, 3.0)
    a1, b1, a2, b2 = comp.p_hat
    assert (a1, b1, a2, b2) == pytest.approx((A1, 0.0, 0.0, B2), abs=0.01)
    w0, th0 = base[-5000:, 1], base[-5000:, 2]
    w1, th1 = log[-5000:, 1], log[-5000:, 2]
    assert _amp(w0, th0, 24) > 0.3                      # ~0.8 rad/s uncompensated
    assert _amp(w1, th1, 24) < 0.03 * _amp(w0, th0, 24)
    assert _amp(w1, th1, 48) < 0.06 * _amp(w0, th0, 48)   # slower pair (Re G smaller at 48/rev)
    # the averaged time constant of the design: after tau the first pair has ~e^-1 left
    comp = CoggingCompensator.design(J, J * 120.0, J * 120.0 ** 2 / 4, w_ref, tau=0.3)
    _speed_loop(comp, w_ref, 0.3)
    assert 0.2 < 1 - math.hypot(*comp.p_hat[:2]) / A1 < 0.55


def test_cogging_weighting_fades_the_compensation_and_freezes_the_estimate():
    comp = CoggingCompensator((24, 48), gamma=1.0, omega_w=20.0, p0=[0.1, 0.0, 0.0, 0.05])
    assert comp.weight(0.0) == 1.0 and comp.weight(-20.0) == pytest.approx(math.exp(-1.0))
    assert comp.compensation(0.0, 0.0) == pytest.approx(-0.1)
    assert comp.compensation(0.0, 40.0) == pytest.approx(-0.1 * math.exp(-2.0))
    assert comp.cogging_estimate(math.pi / 96) == pytest.approx(0.1 * math.cos(math.pi / 4) + 0.05)
    comp.update(DT, 1.0, 0.0, 0.0)                     # full rate at standstill
    assert comp.p_hat[0] == pytest.approx(0.1 + DT)
    frozen = CoggingCompensator((24,), gamma=1.0, omega_w=1e-3, p0=[0.1, 0.0])
    frozen.update(DT, 1.0, 0.0, 100.0)                 # weight exp(-1e5) = 0: no adaptation
    assert frozen.p_hat == [0.1, 0.0]
    assert CoggingCompensator((24,)).weight(1e6) == 1.0   # omega_w = inf: no weighting
    with pytest.raises(ParameterError, match="orders"):
        CoggingCompensator((24, 0))
    with pytest.raises(ParameterError, match="p0"):
        CoggingCompensator((24,), p0=[1.0])
    with pytest.raises(ParameterError, match="omega_w"):
        CoggingCompensator((24,), omega_w=0.0)
    with pytest.raises(InputError, match="omega_err"):
        comp.update(DT, math.nan, 0.0, 0.0)
    # design: gamma = 2 / (tau Re G(j 24 omega_m))
    Om = 24 * 5.0
    G = 1j * Om / (J * (1j * Om) ** 2 + 0.192 * 1j * Om + 5.76)
    assert CoggingCompensator.design(J, 0.192, 5.76, 5.0, 0.5).gamma == pytest.approx(2 / (0.5 * G.real))


# ------------------------------------------------------------- in the FOC core and stage

@pytest.fixture(scope="module")
def spec():
    return load_machine("grcar_pmac")


def _currents(i_d, i_q, theta_e):
    return inverse_clarke(*inverse_park(i_d, i_q, theta_e))


def test_foc_core_with_the_feedback_linearising_q_axis(spec):
    P = spec.parameters
    cfg = PMSMFOCConfig.for_machine(P, V_dc=300.0, i_max=33.0)
    fl = FeedbackLinearisingTorqueControl(P.p, P.Lq, k_pq=2000.0)
    foc = PMSMFOCController(P, cfg, torque_control=fl)
    th_m, w = 0.05, 20.0
    th_e, we = P.p * th_m, P.p * w
    out = foc.compute_output(w + 1.0, *_currents(0.0, 2.0, th_e), th_m, w, DT, flux=FLUX, R_hat=0.3)
    ref = fl.__class__(P.p, P.Lq).compute(out.T_ref, 0.0, 2.0, we, th_e, FLUX, 0.3, DT)
    assert out.u_q == pytest.approx(ref.u_q, rel=1e-9) and out.t_hat == pytest.approx(ref.t_hat)
    assert out.T_ref == pytest.approx(foc.kt * foc.speed_pi.Kp * 1.0)
    assert out.i_q_ref == pytest.approx(out.T_ref / (C * ref.Psi_q))
    foc.update(DT)
    assert foc.q_pi.integral == 0.0                     # the q-current PI is not used
    with pytest.raises(ParameterError, match="torque_control"):
        PMSMFOCController(P, cfg, torque_control="fl")


def test_foc_core_adds_the_cogging_compensation_to_the_torque_reference(spec):
    P = spec.parameters
    cfg = PMSMFOCConfig.for_machine(P, V_dc=300.0, i_max=33.0)
    comp = CoggingCompensator((24, 48), gamma=2.0, p0=[0.2, 0.0, 0.0, 0.0])
    foc = PMSMFOCController(P, cfg, cogging=comp)
    out = foc.compute_output(5.0, 0.0, 0.0, 0.0, 0.0, 5.0, DT)
    assert out.cogging_compensation == pytest.approx(-0.2)
    assert out.T_ref == pytest.approx(-0.2) and out.i_q_ref == pytest.approx(-0.2 / foc.kt)
    foc.update(DT)            # speed error 0 at the reference: the estimate stays
    assert comp.p_hat[0] == 0.2
    foc.compute_output(5.0, 0.0, 0.0, 0.0, 0.0, 6.0, DT)
    foc.update(DT)            # 1 rad/s above the reference at theta = 0: a^_1 grows
    assert comp.p_hat[0] == pytest.approx(0.2 + DT * 2.0 * 1.0)


def test_stage_options_inputs_and_lagged_estimates():
    base = PMSMFOCStage({"dt": DT})
    assert "flux_coefficients_q" not in [i.key for i in base.inputs_used()]
    st = PMSMFOCStage({"dt": DT, "torque_control": "feedback_linearising", "cogging_compensation": True})
    lags = {i.key: i.lag for i in st.inputs_used()}
    assert lags["flux_coefficients_q"] == 1 and lags["flux_coefficients_d"] == 1
    assert st.core.cogging.orders == (24, 48) and st.core.cogging.omega_w == 20.0
    assert st.missing(0, {"phase_currents": 1, "shaft": 1, "speed_reference": 1}) == []
    assert "flux_coefficients_q" in st.missing(1, {"phase_currents": 1, "shaft": 1, "speed_reference": 1,
                                                   "protection_limits": 1})
    cur = {"x": 0.0, "y": 0.0, "z": 0.0}
    shaft = {"position": 0.0, "velocity": 5.0, "effort": None}
    ref = {"position": None, "velocity": 5.0, "effort": None}
    st.step(0, 0, {"phase_currents": cur, "shaft": shaft, "speed_reference": ref})
    assert st.flux == st.core.nominal_flux and st.R_hat == pytest.approx(0.34)
    q = {"x": 0.096, "y": 0.004, "z": 0.002}
    d = {"x": 0.0, "y": 0.0, "z": 0.36}
    st.step(1, int(DT * 1e9), {"phase_currents": cur, "shaft": shaft, "speed_reference": ref,
                               "flux_coefficients_q": q, "flux_coefficients_d": d})
    assert st.flux == EMFCoefficients(0.0, 0.0, 0.096, 0.004, 0.002) and st.R_hat == 0.36
    st.step(2, int(2 * DT * 1e9), {"phase_currents": cur, "shaft": shaft, "speed_reference": ref,
                                   "flux_coefficients_q": None, "flux_coefficients_d": None})
    assert st.flux.Psi_q0 == 0.096                      # a lost estimate keeps the last one
    assert st.describe()["cogging_compensator"]["orders"] == [24, 48]
    with pytest.raises(ParameterError, match="torque_control"):
        PMSMFOCStage({"dt": DT, "torque_control": "nonlinear"})
    with pytest.raises(ParameterError, match="cogging_orders"):
        PMSMFOCStage({"dt": DT, "cogging_compensation": True, "cogging_orders": "24"})
    custom = PMSMFOCStage({"dt": DT, "cogging_compensation": True, "cogging_orders": "[24]",
                           "cogging_gamma": 3.0, "cogging_omega_w": 0.0})
    assert custom.core.cogging.orders == (24,) and custom.core.cogging.gamma == 3.0
    assert custom.core.cogging.weight(1e3) == 1.0


# ------------------------------------------- torque control with the identified K_t (seed 001)

def test_foc_core_torque_control_with_nominal_or_identified_torque_constant(spec):
    P = spec.parameters
    cfg = PMSMFOCConfig.for_machine(P, V_dc=300.0, i_max=33.0)
    foc = PMSMFOCController(P, cfg)
    out = foc.compute_output(123.0, 0.0, 0.0, 0.0, 0.0, 10.0, DT, torque_ref=8.0)
    assert out.i_q_ref == pytest.approx(8.0 / foc.kt) and out.T_ref == pytest.approx(8.0)
    foc.update(DT)
    assert foc.speed_pi.integral == 0.0                 # the speed loop is bypassed
    kt_hot = 0.93 * foc.kt                              # magnets 7 % weaker: identified K_t
    out = foc.compute_output(0.0, 0.0, 0.0, 0.0, 0.0, 10.0, DT, torque_ref=8.0, k_t=kt_hot)
    assert out.i_q_ref == pytest.approx(8.0 / kt_hot)
    out = foc.compute_output(0.0, 0.0, 0.0, 0.0, 0.0, 10.0, DT, torque_ref=100.0, k_t=kt_hot)
    assert out.i_q_ref == 33.0 and out.T_ref == pytest.approx(33.0 * kt_hot)
    with pytest.raises(InputError, match="k_t"):
        foc.compute_output(0.0, 0.0, 0.0, 0.0, 0.0, 10.0, DT, torque_ref=1.0, k_t=0.0)


def test_stage_torque_control_uses_the_identified_psi_q0():
    st = PMSMFOCStage({"dt": DT, "torque_profile": '{"kind": "constant", "value": 8.0}',
                       "torque_constant": "identified"})
    assert {"flux_coefficients_q", "flux_coefficients_d"} <= {i.key for i in st.inputs_used()}
    cur = {"x": 0.0, "y": 0.0, "z": 0.0}
    shaft = {"position": 0.0, "velocity": 100.0, "effort": None}
    ref = {"position": None, "velocity": 0.0, "effort": None}
    out = st.step(0, 0, {"phase_currents": cur, "shaft": shaft, "speed_reference": ref})
    assert out["current_reference"]["y"] == pytest.approx(8.0 / (6 * 0.0957))    # nominal at k = 0
    out = st.step(1, int(DT * 1e9), {"phase_currents": cur, "shaft": shaft, "speed_reference": ref,
                                     "flux_coefficients_q": {"x": 0.089, "y": 0.0, "z": 0.0},
                                     "flux_coefficients_d": {"x": 0.0, "y": 0.0, "z": 0.34}})
    assert out["current_reference"]["y"] == pytest.approx(8.0 / (6 * 0.089))
    assert out["current_reference"]["z"] == pytest.approx(8.0)
    nominal = PMSMFOCStage({"dt": DT, "torque_profile": '{"kind": "constant", "value": 8.0}'})
    assert "flux_coefficients_q" not in {i.key for i in nominal.inputs_used()}
    with pytest.raises(ParameterError, match="torque_profile"):
        PMSMFOCStage({"dt": DT, "torque_constant": "identified"})
    with pytest.raises(ParameterError, match="speed control"):
        PMSMFOCStage({"dt": DT, "torque_profile": "1.0", "cogging_compensation": True})
    with pytest.raises(ParameterError, match="torque_constant"):
        PMSMFOCStage({"dt": DT, "torque_profile": "1.0", "torque_constant": "guessed"})


def test_plant_thermal_speedup_and_estimator_resistance_from_temperature():
    from drive_estimators.pmsm_flux_estimator_stage import PMSMFluxEstimatorStage
    from drive_plant.pmsm_plant_stage import PMSMPlantStage

    fast = PMSMPlantStage({"dt": DT, "thermal_speedup": 100.0})
    base = PMSMPlantStage({"dt": DT})
    assert fast.extras.thermal.C_s == pytest.approx(base.extras.thermal.C_s / 100)
    assert fast.extras.thermal.C_r == pytest.approx(base.extras.thermal.C_r / 100)
    with pytest.raises(ParameterError, match="thermal_speedup"):
        PMSMPlantStage({"dt": DT, "thermal_speedup": 0.5})
    sensor = PMSMPlantStage({"dt": DT, "torque_sensor": True, "omega0": 10.0})
    assert sensor.initial_outputs()["shaft"]["effort"] == pytest.approx(sensor.plant.motor.shaft_torque())
    assert base.initial_outputs()["shaft"]["effort"] is None
    est = PMSMFluxEstimatorStage({"dt": DT, "resistance_from_temperature": True})
    assert "temperature_stator" in {i.key for i in est.inputs_used()}
    m = {"phase_currents": {"x": 1.0, "y": -0.5, "z": -0.5}, "phase_voltages": {"x": 0.0, "y": 0.0, "z": 0.0},
         "shaft": {"position": 0.0, "velocity": 10.0, "effort": None},
         "temperature_stator": {"temperature": 120.0, "variance": 0.0}}
    out = est.step(0, 0, m)
    assert out["flux_coefficients_d"]["z"] == pytest.approx(0.34 * (1 + 3.93e-3 * 100.0))
    assert est.step(1, int(DT * 1e9), {**m, "temperature_stator": None}) == {}      # needed: a fault
    assert "temperature" in est.faults[-1]
    with pytest.raises(ParameterError, match="exclude"):
        PMSMFluxEstimatorStage({"dt": DT, "resistance_from_temperature": True, "estimate_resistance": True})
