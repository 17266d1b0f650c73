"""MRAS speed estimator with a voltage-model reference (seed 001, eq. (9.26), (9.27)-(9.31))."""

import cmath
import math

import numpy as np
import pytest

from drive_core.errors import ParameterError
from drive_core.machines import load_machine
from drive_estimators.mras_speed_estimator import MRASSpeedEstimator
from drive_plant.induction_motor import InductionMotor

PARAMS = load_machine("aeg_eam90sy4").parameters.replace(T_coulomb=0.0, T_static=0.0)
V_RATED = 400 / math.sqrt(3) * math.sqrt(2)


def _vf_run(est, dt, T, Rr_factor=1.0, f_end=30.0, T_L=4.0, pe_amplitude=0.0, adapt_from=1.0,
            seed=1):
    """The IM core fed V/f (ramp to ``f_end``), the estimator on its current and voltage.

    ``pe_amplitude``: the voltage (so the flux) magnitude switches by +-that fraction every
    20 ms at random from ``adapt_from`` on: the persistently exciting flux of (9.27)-(9.31).
    Returns arrays t, true electrical speed, estimated speed, Rr estimate / true Rr.
    """
    motor = InductionMotor(PARAMS)
    rng = np.random.default_rng(seed)
    Rr_true = Rr_factor * PARAMS.Rr
    isa, isb, _, _ = motor.currents()
    est.step(complex(isa, isb), 0j)
    theta, level = 0.0, 1.0
    n, every = int(round(T / dt)), int(round(0.02 / dt))
    out = np.empty((n, 4))
    adapt_Rr = est.adapt_Rr
    for k in range(n):
        t = k * dt
        f = min(f_end, 5.0 + (f_end - 5.0) * t / 0.8)
        w = 2 * math.pi * f
        if pe_amplitude and t >= adapt_from and k % every == 0:
            level = 1.0 + pe_amplitude * (1.0 if rng.random() < 0.5 else -1.0)
        v = (V_RATED * f / 50.0 + 15.0) * level * cmath.exp(1j * (theta + w * dt / 2))
        theta += w * dt
        motor.advance(dt, v.real, v.imag, T_L, Rr=Rr_true)
        isa, isb, _, _ = motor.currents()
        est.adapt_Rr = adapt_Rr and t >= adapt_from
        w_est = est.step(complex(isa, isb), v)
        out[k] = (t, PARAMS.p * motor.omega_m, w_est, est.Rr / Rr_true)
    return out.T


def test_speed_is_tracked_through_acceleration_and_load():
    dt = 1e-4
    est = MRASSpeedEstimator(PARAMS, dt)
    t, w, w_hat, _ = _vf_run(est, dt, T=1.2, f_end=40.0)
    late = t > 0.1   # after the filters' and adaptation's start-up
    assert np.max(np.abs(w_hat[late] - w[late])) < 0.01 * np.max(w) + 0.5
    assert est.omega_m == pytest.approx(w_hat[-1] / PARAMS.p)


def test_rotor_resistance_error_biases_the_speed():
    """A 30 % rotor-resistance error (epsilon = 0.3) appears as a speed error ~ the slip error."""
    dt = 2e-4
    est = MRASSpeedEstimator(PARAMS, dt)
    t, w, w_hat, _ = _vf_run(est, dt, T=1.5, Rr_factor=1.3)
    slip = 2 * math.pi * 30.0 - w[-1]
    err = w_hat[-1] - w[-1]
    # the model with the smaller Rr needs less slip for the same current: it over-estimates speed
    assert err > 0.1 * slip
    assert err < 0.5 * slip


def test_speed_and_rotor_resistance_need_persistent_excitation():
    """(9.27)-(9.31): under a constant flux the Rr estimate gets no information; with a
    rich (PRBS) flux modulation it converges beside the speed."""
    dt = 2e-4
    const = MRASSpeedEstimator(PARAMS, dt, adapt_Rr=True, K_R=300.0)
    t, w, w_hat, r_const = _vf_run(const, dt, T=5.0, Rr_factor=1.3)
    pe = MRASSpeedEstimator(PARAMS, dt, adapt_Rr=True, K_R=300.0)
    t, w, w_hat, r_pe = _vf_run(pe, dt, T=5.0, Rr_factor=1.3, pe_amplitude=0.3)
    start = 1.0 / 1.3
    late = t > 3.0
    assert abs(r_const[-1] - start) < 0.01                 # stuck where it started
    assert abs(np.mean(r_pe[late]) - 1.0) < 0.05           # found the true Rr
    assert np.percentile(np.abs(r_pe[late] - 1.0), 90) < 0.08   # the excitation makes it jitter


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="K_p"):
        MRASSpeedEstimator(PARAMS, 1e-4, K_p=0.0)
    with pytest.raises(ParameterError, match="dt"):
        MRASSpeedEstimator(PARAMS, float("nan"))
    est = MRASSpeedEstimator(PARAMS, 1e-4)
    with pytest.raises(ParameterError, match="non-finite"):
        est.step(0j, complex(float("inf"), 0))
    with pytest.raises(ParameterError, match="Rs"):
        est.set_Rs(-1.0)
