"""drive_diagnosis.shooting: held-out prediction errors in the fit's band and wideband.

The angle's prediction error is the double integral of the mechanical equation error over
each 40 ms window (shooting.py). Driven by an encoder's quantisation alone, its wideband rms
is the count's floor ``q / sqrt 12`` (no plant model predicts it); through the equation's
state-variable filter it falls far below, while a slow torque error (a Coulomb friction, the
kind of missing physics the benchmark hides) keeps its size in band.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from drive_diagnosis.equations import Equation
from drive_diagnosis.shooting import prediction_errors

DT = 1e-4
J = 2e-3
COUNTS = 4096


def _setup():
    t = np.arange(0.0, 1.0, DT)
    n = len(t)
    w = 30.0 * np.sin(2 * np.pi * 1.5 * t) + 5.0
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * DT)])
    q = 2 * np.pi / COUNTS
    theta_meas = q * np.round(theta / q)
    # the mechanical equation error the quantisation makes: -J times the second difference of
    # the angle error, centred on the sample
    e = theta_meas - theta
    acc = np.zeros(n)
    acc[1:-1] = (e[2:] - 2 * e[1:-1] + e[:-2]) / DT ** 2
    eps_q = -J * acc
    mask = np.ones(n, bool)
    eq = Equation("M", eps_q, "N m", "theta_m", 2, J, "dJ", mask, 150.0)
    ctx = SimpleNamespace(sig=SimpleNamespace(dt=DT, n=n), spec=SimpleNamespace(sensors=SimpleNamespace(speed_window=1e-3)))
    coulomb = 0.01 * np.sign(w)       # 0.01 N m against the motion
    return ctx, eq, eps_q, coulomb, mask, q


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2)))


def test_quantisation_floor_wideband_and_in_band():
    ctx, eq, eps_q, _, mask, q = _setup()
    wide = _rms(prediction_errors(ctx, eq, eps_q, J, mask)["theta_m"])
    band = _rms(prediction_errors(ctx, eq, eq.filt(eps_q, DT), J, mask)["theta_m"])
    floor = q / np.sqrt(12.0)
    assert 0.6 * floor < wide < 1.3 * floor
    assert band < 0.35 * floor


def test_a_slow_torque_error_keeps_its_size_in_band():
    ctx, eq, eps_q, coulomb, mask, q = _setup()
    e_wide = _rms(prediction_errors(ctx, eq, coulomb, J, mask)["theta_m"])
    e_band = _rms(prediction_errors(ctx, eq, eq.filt(coulomb, DT), J, mask)["theta_m"])
    assert abs(e_band / e_wide - 1.0) < 0.1
    # with the quantisation on top: the friction is plainly seen above the in-band floor and
    # hardly above the wideband one
    both = eps_q + coulomb
    floor_band = _rms(prediction_errors(ctx, eq, eq.filt(eps_q, DT), J, mask)["theta_m"])
    floor_wide = _rms(prediction_errors(ctx, eq, eps_q, J, mask)["theta_m"])
    r_band = _rms(prediction_errors(ctx, eq, eq.filt(both, DT), J, mask)["theta_m"]) / floor_band
    r_wide = _rms(prediction_errors(ctx, eq, both, J, mask)["theta_m"]) / floor_wide
    assert r_band > 3.0 * r_wide
