"""The linearised load-torque adaptation loop (drive_control.irfoc_design) and the gains it justifies."""

import math

import numpy as np
import pytest

from drive_control.irfoc import IRFOCConfig
from drive_control.irfoc_design import mismatch_dynamics, mismatch_step
from drive_core.machines import load_machine

SPEC = load_machine("aeg_eam90sy4")
P = SPEC.parameters
RPM = math.pi / 30
DT = 2e-4


def test_voltage_fed_mode_and_static_gain():
    A, B, C = mismatch_dynamics(P, 1000 * RPM, 6.7, 2.2)
    ev = np.linalg.eigvals(A)
    mode = ev[np.argmin(np.abs(np.abs(ev.imag) - 100))]
    assert 85 < abs(mode.imag) < 110 and -mode.real / abs(mode) < 0.2     # lightly damped
    G0 = -C @ np.linalg.solve(A, B)
    Kt_imr = 1.5 * P.p * P.Lm ** 2 / P.Lr * 2.2
    assert G0 == pytest.approx(1.0 / Kt_imr, rel=0.15)                   # ~ 1/(Kt |imr|) A per N m


OPS = ((1000 * RPM, 6.7), (1000 * RPM, 0.0), (300 * RPM, 3.35), (SPEC.rated.omega, 6.7),
       (100 * RPM, 1.0))
damp = lambda p: np.min(-p.real / np.abs(p))


def _cfg(design):
    return IRFOCConfig.for_machine(P, imr_rated=2.2, omega_base=SPEC.rated.omega, i_max=7.07,
                                   load_design=design)


def test_a_pi_cannot_cross_above_the_mode():
    cfg = _cfg("pi")
    peaks = {}
    for op in OPS[:4]:
        A, B, C = mismatch_dynamics(P, *op, 2.2)
        r = mismatch_step(A, B, C, cfg.load_Kp, cfg.load_Ki, DT, T=1.0)
        assert r["poles"].real.max() < -3.0
        assert r["T_L_est"][-1] == pytest.approx(1.0, abs=0.05)          # converges
        peaks[op] = r["peak_e_omega"] / RPM
    assert 10.0 < max(peaks.values()) < 17.0                              # r/min per N m
    # a 30x larger proportional gain halves the peak only by undamping the mode (ringing)
    A, B, C = mismatch_dynamics(P, 1000 * RPM, 6.7, 2.2)
    base = mismatch_step(A, B, C, cfg.load_Kp, cfg.load_Ki, DT)
    big = mismatch_step(A, B, C, 30 * cfg.load_Kp, cfg.load_Ki, DT)
    assert big["peak_e_omega"] > 0.4 * base["peak_e_omega"]
    assert damp(big["poles"]) < 0.2 * damp(base["poles"]) and damp(big["poles"]) < 0.01


def test_lead_design_crosses_at_250_rad_s_damped_at_every_operating_point():
    cfg = _cfg("lead")
    assert cfg.load_wp / cfg.load_wz == pytest.approx(10.0)
    assert math.sqrt(cfg.load_wp * cfg.load_wz) == pytest.approx(250.0)
    pi = _cfg("pi")
    for op in OPS:
        A, B, C = mismatch_dynamics(P, *op, 2.2)
        r = mismatch_step(A, B, C, cfg.load_Kp, cfg.load_Ki, DT, T=1.5, wz=cfg.load_wz, wp=cfg.load_wp)
        assert r["poles"].real.max() < -3.0 and damp(r["poles"]) > 0.15, op
        assert r["T_L_est"][-1] == pytest.approx(1.0, abs=0.05)
        assert r["peak_e_omega"] / RPM < 4.5                               # r/min per N m
        r_pi = mismatch_step(A, B, C, pi.load_Kp, pi.load_Ki, DT, T=0.3)
        assert r["peak_e_omega"] < 0.35 * r_pi["peak_e_omega"]
