"""Gopinath rotor-flux observer (seed 001, eqs. (9.10)-(9.15)) against the rig's IM core."""

import cmath
import math

import pytest

from drive_core.errors import ParameterError
from drive_core.machines import load_machine
from drive_estimators.rotor_flux_observer import (
    MotorMatrices, RotorFluxObserver, observer_gain, steady_state_flux_ratio)
from drive_plant.induction_motor import InductionMotor

PARAMS = load_machine("aeg_eam90sy4").parameters
DT = 1e-4


def _run(design, W, f_s=25.0, f_slip=3.0, Rr_factor=1.0, T=0.8, psi0=0j):
    """Observer on the IM core at constant speed, fed with a sinusoidal voltage."""
    p = PARAMS.replace(J=1e6, T_coulomb=0.0, T_static=0.0)
    w_s, w_sl = 2 * math.pi * f_s, 2 * math.pi * f_slip
    w_r = w_s - w_sl
    Rr_true = Rr_factor * p.Rr
    # start on the steady state of the true machine (no start transient to wait for)
    m = MotorMatrices.of(p, w_r, Rr=Rr_true)
    psi_r = 0.8 + 0j
    i_s = (1j * w_s - m.A22) * psi_r / m.A21
    v = (1j * w_s * i_s - m.A11 * i_s - m.A12 * psi_r) / m.B1
    sigma_Ls = p.Ls - p.Lm ** 2 / p.Lr
    psi_s = sigma_Ls * i_s + p.Lm / p.Lr * psi_r
    motor = InductionMotor(p, psi_s=(psi_s.real, psi_s.imag), psi_r=(psi_r.real, psi_r.imag),
                           omega_m=w_r / p.p)
    obs = RotorFluxObserver(p, DT, design=design, W=W)
    obs.reset(psi0)
    isa, isb, _, _ = motor.currents()
    obs.step(complex(isa, isb), 0j, w_r)
    errs = []
    n = int(round(T / DT))
    for k in range(n):
        # the voltage averaged over the period, as the inverter applies it
        vk = v * cmath.exp(1j * w_s * (k + 0.5) * DT) * (math.sin(w_s * DT / 2) / (w_s * DT / 2))
        motor.advance(DT, vk.real, vk.imag, 0.0, Rr=Rr_true)
        isa, isb, _, _ = motor.currents()
        est = obs.step(complex(isa, isb), vk, w_r)
        errs.append(est / complex(motor.psi_ra, motor.psi_rb))
    return errs


@pytest.mark.parametrize("design,W", [("skew", 0.0), ("skew", 3.0), ("proportional", 2.0),
                                      ("current_model", 0.0)])
def test_steady_state_ratio_is_one_on_the_nominal_machine(design, W):
    for f in (1.0, 10.0, 50.0):
        q = steady_state_flux_ratio(PARAMS, 2 * math.pi * f, 2 * math.pi * 2.0, design, W)
        assert abs(q - 1.0) < 1e-12


def test_skew_gain_closed_form_and_error_poles():
    w_r = 2 * math.pi * 20
    m = MotorMatrices.of(PARAMS, w_r)
    for W in (0.0, 1.0, 3.0):
        G = observer_gain(m, w_r, "skew", W)
        # G = W / (c (1 - j omega_r tau_r)) (module docstring); W = 0: the current model
        assert abs(G - W / (m.c * (1 - 1j * w_r * m.tau_r))) < 1e-12 * (1 + abs(G))
        # error dynamics -H = A22 - G A12 = -((1 + W)/tau_r) + j omega_r   (eqs. 9.12-9.14)
        assert abs((m.A22 - G * m.A12) - complex(-(1 + W) / m.tau_r, w_r)) < 1e-9


def test_observer_converges_faster_with_larger_W():
    e0 = [abs(q - 1) for q in _run("current_model", 0.0, psi0=0j, T=0.1)]
    e3 = [abs(q - 1) for q in _run("skew", 3.0, psi0=0j, T=0.1)]
    tau_r = PARAMS.Lr / PARAMS.Rr
    k = int(0.05 / DT)   # after 50 ms (half a rotor time constant)
    t = (k + 1) * DT
    # the error decays as exp(-(1 + W) t / tau_r): eqs. (9.12)-(9.14)
    assert e0[k] == pytest.approx(math.exp(-t / tau_r), rel=0.02)
    assert e3[k] == pytest.approx(math.exp(-4 * t / tau_r), rel=0.02)
    assert e3[-1] < 0.02 and e3[-1] < 0.05 * e0[-1]


def test_detuned_rotor_resistance_matches_the_steady_state_analysis():
    """epsilon = 0.3 (Rr 30 % above the observer's): simulated error = analysed error."""
    for design, W in (("current_model", 0.0), ("skew", 3.0)):
        q_sim = _run(design, W, Rr_factor=1.3, T=0.6)[-1]
        q_ana = steady_state_flux_ratio(PARAMS, 2 * math.pi * 25, 2 * math.pi * 3, design, W,
                                        Rr_true=1.3 * PARAMS.Rr)
        assert abs(q_sim - q_ana) < 0.01, (design, q_sim, q_ana)
    # the skew-symmetric placement reduces the flux magnitude error of the current model
    cm = steady_state_flux_ratio(PARAMS, 2 * math.pi * 25, 2 * math.pi * 3, "current_model", 0,
                                 Rr_true=1.3 * PARAMS.Rr)
    sk = steady_state_flux_ratio(PARAMS, 2 * math.pi * 25, 2 * math.pi * 3, "skew", 3,
                                 Rr_true=1.3 * PARAMS.Rr)
    assert abs(abs(sk) - 1) < 0.25 * abs(abs(cm) - 1)


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="design"):
        RotorFluxObserver(PARAMS, DT, design="fast")
    with pytest.raises(ParameterError, match="W must"):
        RotorFluxObserver(PARAMS, DT, W=-1.0)
    with pytest.raises(ParameterError, match="dt"):
        RotorFluxObserver(PARAMS, 0.0)
    obs = RotorFluxObserver(PARAMS, DT)
    with pytest.raises(ParameterError, match="non-finite"):
        obs.step(complex(float("nan"), 0), 0j, 0.0)
