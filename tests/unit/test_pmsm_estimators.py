"""Unit tests of the PMSM flux/torque and resistance estimators (seed 003, eqs. (5)-(13), (26)).

The paper's Fig. 3 experiment at the core level: the plant (``drive_plant.pmsm``, with the
injected Psi6 = 0.004 Vs, Psi12 = 0.002 Vs and cogging) runs at constant speed under a speed
PI and dq current PIs written here, at 10 kHz; the estimators get the sampled currents,
voltages, speed and angle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_core.pmsm_params import FluxHarmonics, grcar_pmac_extras
from drive_estimators.pmsm_flux_estimator import (FluxAndResistanceEstimator, FourierFluxEstimator,
                                                  ResistanceEstimator, TotalFluxEstimator)
from drive_plant.pmsm import PMSMMotor

DT = 1.0e-4


@pytest.fixture(scope="module")
def P():
    return load_machine("grcar_pmac").parameters


@pytest.fixture(scope="module")
def X():
    return grcar_pmac_extras()


class _PI:
    def __init__(self, kp, ki, lim, x0=0.0):
        self.kp, self.ki, self.lim, self.x = kp, ki, lim, x0

    def __call__(self, e):
        u = self.kp * e + self.x
        us = max(-self.lim, min(self.lim, u))
        if us == u:
            self.x += self.ki * e * DT
        return us


def run(P, plant, w_ref, T, estimators=(), T_L=1.9, id_ref=0.0, events=()):
    """Speed PI (100 rad/s) -> i_q*, dq current PIs (2000 rad/s) with decoupling -> u_dq.

    ``events``: (time, callable(plant)) applied at that time. Returns per-sample records
    ``(t, theta_e, omega_e, i_d, i_q, [estimates...])``.
    """
    kt = 1.5 * P.p * P.psi_pm
    speed = _PI(P.J * 100 / kt, P.J * 100 / kt * 25, 30.0, x0=T_L / kt)
    cd = _PI(P.Ld * 2000, P.R * 2000, 170.0)
    cq = _PI(P.Lq * 2000, P.R * 2000, 170.0)
    events = list(events)
    out = []
    for k in range(int(round(T / DT))):
        t = k * DT
        while events and t >= events[0][0]:
            events.pop(0)[1](plant)
        i_d, i_q, w = plant.i_d, plant.i_q, plant.omega_m
        we, the = P.p * w, P.p * plant.theta_m
        iq_ref = speed(w_ref - w)
        ud = cd(id_ref - i_d) - we * P.Lq * i_q
        uq = cq(iq_ref - i_q) + we * P.Ld * i_d + we * P.psi_pm
        ests = [e.step(DT, (ud, uq), (i_d, i_q), we, the) for e in estimators]
        out.append((t, the, we, i_d, i_q, ests))
        plant.step(DT, ud, uq, T_L)
    return out


def fit_harmonics(theta, y):
    """Least squares y ~ c0 + sum_n (a_n cos n theta + b_n sin n theta), n = 6, 12."""
    A = np.column_stack([np.ones_like(theta), np.cos(6 * theta), np.sin(6 * theta),
                         np.cos(12 * theta), np.sin(12 * theta)])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return c


def test_fourier_estimator_converges_to_the_plants_flux_fig3(P, X):
    """Fig. 3: Psi0, Psi6, Psi12 in steady state, from a 15 % low initial Psi0."""
    wm = 50.0
    plant = PMSMMotor(P, X, omega_m=wm)
    est = FourierFluxEstimator.design(P, P.p * wm, tau=0.1, p0=(0, 0, 0.85 * P.psi_pm, 0, 0))
    rec = run(P, plant, wm, 1.2, [est])
    true = plant.emf_coefficients()
    got = est.coefficients
    # Psi0 within 0.05 %, Psi6/Psi12 within 2 %, the absent d-axis harmonics below 2e-5 Vs
    assert got.Psi_q0 == pytest.approx(true.Psi_q0, rel=5e-4)
    assert got.Psi_q6 == pytest.approx(0.004, rel=0.02)
    assert got.Psi_q12 == pytest.approx(0.002, rel=0.02)
    assert abs(got.Psi_d6) < 2e-5 and abs(got.Psi_d12) < 2e-5
    # converged: the last 0.3 s hardly move
    mid = rec[-3000][5][0].coefficients
    assert abs(mid.Psi_q12 - got.Psi_q12) < 2e-5
    # estimated torque (13) follows the plant's electromagnetic torque (with its ripple)
    te_hat = np.array([r[5][0].t_e for r in rec[-2000:]])
    te_true = np.array([1.5 * P.p * (plant.emf_flux(r[1])[0] * r[3] + plant.emf_flux(r[1])[1] * r[4])
                        for r in rec[-2000:]])
    assert np.sqrt(np.mean((te_hat - te_true) ** 2)) < 0.01 * np.mean(te_true)
    assert te_true.std() > 0.01                         # there is a ripple to follow


def test_fourier_estimator_all_five_coefficients_hot_magnet(P, X):
    """General harmonics (non-zero d-axis terms) and a magnet at 80 degC (s = 0.94)."""
    Xg = X.replace(flux=FluxHarmonics(psi_d6=0.0006, psi_d12=-0.0002, psi_q6=0.0004, psi_q12=0.00015))
    wm = 40.0
    plant = PMSMMotor(P, Xg, omega_m=wm, T_s=80.0, T_r=80.0)
    est = FourierFluxEstimator.design(P, P.p * wm, tau=0.1,
                                      R=plant.resistance())   # R known (winding at 80 degC)
    run(P, plant, wm, 1.2, [est])
    true = plant.emf_coefficients().as_tuple()
    assert true[2] == pytest.approx(0.94 * P.psi_pm, rel=2e-3)
    for g, t in zip(est.coefficients.as_tuple(), true):
        assert g == pytest.approx(t, abs=max(2e-5, 0.02 * abs(t)))


def test_total_flux_estimator_tracks_mean_and_harmonics_at_low_speed(P, X):
    wm = 10.0
    plant = PMSMMotor(P, X, omega_m=wm)
    est = TotalFluxEstimator.design(P, P.p * wm, omega_n=2500.0)
    rec = run(P, plant, wm, 0.6, [est])
    tail = rec[-3000:]
    th = np.array([r[1] for r in tail])
    psi_q = np.array([r[5][0].Psi_q for r in tail])
    psi_d = np.array([r[5][0].Psi_d for r in tail])
    c = fit_harmonics(th, psi_q)
    assert c[0] == pytest.approx(P.psi_pm, rel=2e-3)
    assert math.hypot(c[1], c[2]) == pytest.approx(0.004, rel=0.1)
    assert math.hypot(c[3], c[4]) == pytest.approx(0.002, rel=0.15)
    assert np.abs(fit_harmonics(th, psi_d)).max() < 5e-4
    # the phase lag grows with speed (the paper's argument for the Fourier estimator)
    plant2 = PMSMMotor(P, X, omega_m=60.0)
    est2 = TotalFluxEstimator.design(P, P.p * 10.0, omega_n=2500.0)
    est2.gamma *= (10.0 / 60.0) ** 2                     # same omega_n at the new speed
    rec2 = run(P, plant2, 60.0, 0.3, [est2])
    tail2 = rec2[-1000:]
    c2 = fit_harmonics(np.array([r[1] for r in tail2]), np.array([r[5][0].Psi_q for r in tail2]))
    assert math.hypot(c2[3], c2[4]) < 0.8 * math.hypot(c[3], c[4])


def test_resistance_estimator_follows_a_step_in_R(P, X):
    """d-axis excitation id* = -3 A; R_series steps 0 -> 0.1 ohm (+29 %) at 0.4 s."""
    wm = 50.0
    plant = PMSMMotor(P, X, omega_m=wm)
    r_est = ResistanceEstimator(P, k_R=0.5, R0=0.8 * P.R)        # starts 20 % low
    rec = run(P, plant, wm, 1.2, [r_est], id_ref=-3.0,
              events=[(0.4, lambda pl: setattr(pl, "R_series", 0.1))])
    R_before = rec[int(0.39 / DT)][5][0]
    assert R_before == pytest.approx(P.R, rel=0.01)
    R_end = r_est.R_hat
    assert R_end == pytest.approx(plant.resistance(), rel=0.01)
    assert plant.resistance() == pytest.approx(0.44, rel=1e-3)
    # time to come within 2 % after the step
    Rs = np.array([r[5][0] for r in rec])
    ts = np.array([r[0] for r in rec])
    settled = ts[(ts > 0.4) & (np.abs(Rs - 0.44) > 0.02 * 0.44)].max() - 0.4
    assert settled < 0.4
    # without d-axis current R is not observable: the estimate does not move
    plant0 = PMSMMotor(P, X, omega_m=wm)
    r0 = ResistanceEstimator(P, k_R=0.5, R0=0.8 * P.R)
    run(P, plant0, wm, 0.2, [r0], id_ref=0.0)
    assert abs(r0.R_hat - 0.8 * P.R) < 0.02 * P.R


def test_resistance_error_biases_flux_and_online_R_removes_it(P, X):
    """The paper: increased resistance "introduces steady-state error in the flux estimate"."""
    wm = 20.0
    plant = PMSMMotor(P, X, omega_m=wm, R_series=0.1)
    fixed = FourierFluxEstimator.design(P, P.p * wm, tau=0.1)
    combo = FluxAndResistanceEstimator(FourierFluxEstimator.design(P, P.p * wm, tau=0.1),
                                       ResistanceEstimator(P, k_R=0.5))
    rec = run(P, plant, wm, 1.2, [fixed, combo], id_ref=-3.0)
    i_q = np.mean([r[4] for r in rec[-2000:]])
    bias = fixed.coefficients.Psi_q0 - plant.emf_coefficients().Psi_q0
    assert bias == pytest.approx(0.1 * i_q / (P.p * wm), rel=0.1)   # dR i_q / omega_e
    assert combo.resistance.R_hat == pytest.approx(plant.resistance(), rel=0.01)
    assert combo.flux.coefficients.Psi_q0 == pytest.approx(plant.emf_coefficients().Psi_q0, rel=1e-3)


def test_estimator_inputs_are_checked(P):
    e = FourierFluxEstimator(P)
    with pytest.raises(InputError, match="u_dq"):
        e.step(DT, (float("nan"), 0.0), (0.0, 0.0), 10.0, 0.0)
    with pytest.raises(InputError, match="i_dq"):
        e.step(DT, (0.0, 0.0), (1.0,), 10.0, 0.0)
    with pytest.raises(InputError, match="dt"):
        TotalFluxEstimator(P).step(-1.0, (0.0, 0.0), (0.0, 0.0), 10.0, 0.0)
    with pytest.raises(InputError, match="omega_e"):
        ResistanceEstimator(P).step(DT, (0.0, 0.0), (0.0, 0.0), float("inf"), 0.0)
    with pytest.raises(ParameterError, match="gamma"):
        FourierFluxEstimator(P, gamma=-1.0)
    with pytest.raises(ParameterError, match="p0"):
        FourierFluxEstimator(P, p0=(1.0, 2.0))


def test_fourier_estimator_stays_stable_at_high_speed(P, X):
    """At 200 rad/s (12th harmonic at 1.5 kHz, 10 kHz sampling) the sampled-data gradient keeps
    the 12th-harmonic adaptation stable (pairing the held error with the turning regressor
    made it diverge there: Psi^_q12 beyond 0.3 Vs within 0.2 s)."""
    wm = 200.0
    plant = PMSMMotor(P, X, omega_m=wm)
    est = FourierFluxEstimator.design(P, P.p * wm, tau=0.1)
    rec = run(P, plant, wm, 0.4, [est])
    q12 = np.array([r[5][0].coefficients.Psi_q12 for r in rec])
    got, true = est.coefficients, plant.emf_coefficients()
    assert np.all(np.abs(q12) < 0.01)
    assert got.Psi_q0 == pytest.approx(true.Psi_q0, rel=1e-3)
    assert got.Psi_q6 == pytest.approx(0.004, rel=0.05)
    assert got.Psi_q12 == pytest.approx(0.002, rel=0.1)
