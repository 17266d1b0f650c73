"""The voltage-reference delay is estimated from the recording (drive_diagnosis.timing).

The recordings here are made in this file, by a current-controlled RL load with back EMF
(exact solution over piecewise-constant voltages) whose controller applies each reference
``d`` periods after its sample, as a DSP drive does: no code of the rig's plants.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_diagnosis.timing import GRID, dc_delay, delayed, im_delay, period_delay, pmsm_delay, row_delay

T = 1e-4          # control period [s]


def test_delayed_is_the_period_average_of_the_reference_in_force():
    v = np.arange(10.0)
    assert np.array_equal(delayed(v, 0.0), v)
    assert np.array_equal(delayed(v, 1.0), np.r_[0.0, v[:-1]])
    # 0.25: the previous row's reference for the first quarter of the period
    assert np.allclose(delayed(v, 0.25)[3:], 0.75 * v[3:] + 0.25 * v[2:-1])
    assert np.allclose(delayed(v, 1.5)[3:], 0.5 * v[2:-1] + 0.5 * v[1:-2])
    # negative: a decimated row's interval holds references computed after its own sample
    assert np.allclose(delayed(v, -0.5)[:-1], v[:-1] + 0.5)
    # row delay <-> control periods for rows every N periods: the mean computation instant
    assert row_delay(1.0, 1.0) == 1.0 and period_delay(row_delay(1.5, 0.25), 0.25) == pytest.approx(1.5)
    assert row_delay(0.0, 0.25) == pytest.approx(-0.375)


def _rl_drive(d: float, n: int = 6000, seed: int = 0, R=1.2, L=3e-3, Ke=0.3, noise=0.01):
    """A PI current loop on an RL load with back EMF ``Ke omega``; the reference computed
    from the sample at ``t_k`` is applied ``d`` periods later (fractional: the previous one
    for the first part of the period)."""
    rng = np.random.default_rng(seed)
    m, f = int(math.floor(d)), d - math.floor(d)
    omega = 80.0 * np.sin(2 * np.pi * 3.0 * np.arange(n) * T)
    i_ref = np.repeat(rng.uniform(-4, 4, n // 200 + 1), 200)[:n]
    kp, ki = 0.5 * L / (3 * T), 0.5 * R / (3 * T)
    tau = L / R
    i, integ = 0.0, 0.0
    v_ref = np.zeros(n)
    i_meas = np.zeros(n)
    hist = [0.0] * (m + 2)            # references not yet applied, oldest first

    def advance(i, v, e, h):
        a = math.exp(-h / tau)
        return i * a + (v - e) / R * (1 - a)
    for k in range(n):
        i_meas[k] = i + noise * rng.standard_normal()
        err = i_ref[k] - i_meas[k]
        integ += ki * T * err
        v_ref[k] = kp * err + integ + Ke * omega[k]
        hist.append(v_ref[k])
        new, old = hist[-1 - m], hist[-2 - m]
        e = Ke * omega[k]
        i = advance(i, old, e, f * T)
        i = advance(i, new, e, (1 - f) * T)
    return i_meas, v_ref, omega


@pytest.mark.parametrize("d", [0.0, 0.5, 1.0, 1.5, 2.0])
def test_dc_delay_is_found_within_a_tenth_of_a_period(d):
    i, v, w = _rl_drive(d)
    est = dc_delay(i, v, w)
    assert est.delay == pytest.approx(d, abs=0.1), est
    assert 0 < est.sd < 0.3
    # the cost curve has its minimum there and rises on both sides (or at the grid's edge)
    assert est.cost.min() == 0.0 and np.isfinite(est.cost).all() and len(est.cost) == len(GRID)


def test_dc_delay_does_not_need_the_nominal_parameters():
    """The regression's coefficients are free: an R three times larger, another L and Ke."""
    i, v, w = _rl_drive(1.0, R=3.6, L=1.5e-3, Ke=0.5, seed=3)
    assert dc_delay(i, v, w).delay == pytest.approx(1.0, abs=0.1)


def _pm_drive(d: float, n: int = 6000, seed: int = 0, R=0.35, L=2e-3, psi=0.1, p=4):
    """The same in the rotor frame of a surface PMSM turning at a varying speed; references
    turned to the stationary frame at the sample's angle, as a drive's inverse Park does."""
    rng = np.random.default_rng(seed)
    m, f = int(math.floor(d)), d - math.floor(d)
    wm = 60.0 + 40.0 * np.sin(2 * np.pi * 2.0 * np.arange(n) * T)
    th = np.cumsum(wm) * T * p
    kp, ki = 0.5 * L / (3 * T), 0.5 * R / (3 * T)
    i = np.zeros(2, complex)[0]
    integ = 0j
    i_ref = np.repeat(rng.uniform(-5, 5, n // 150 + 1) + 1j * rng.uniform(-5, 5, n // 150 + 1), 150)[:n]
    v_s = np.zeros(n, complex)
    i_dq = np.zeros(n, complex)
    hist = [0j] * (m + 2)
    for k in range(n):
        i_dq[k] = i + 0.01 * (rng.standard_normal() + 1j * rng.standard_normal())
        err = i_ref[k] - i_dq[k]
        integ += ki * T * err
        v_dq = kp * err + integ + 1j * p * wm[k] * (L * i_dq[k] + psi)
        v_s[k] = v_dq * np.exp(1j * th[k])
        hist.append(v_s[k])
        for vv, h in ((hist[-2 - m], f * T), (hist[-1 - m], (1 - f) * T)):
            if h <= 0:
                continue
            vr = vv * np.exp(-1j * (th[k] + 0.5 * p * wm[k] * T))   # rotor frame, mid period
            we = p * wm[k]
            # di/dt = (v - R i - j we (L i + psi)) / L over h (frozen speed): Euler substeps
            for _ in range(4):
                i = i + (h / 4) * (vr - R * i - 1j * we * (L * i + psi)) / L
    mid = th + 0.5 * p * wm * T
    return i_dq, v_s, mid, p * wm


@pytest.mark.parametrize("d", [0.0, 1.0, 1.5])
def test_pmsm_delay(d):
    i, v_s, mid, we = _pm_drive(d)
    est = pmsm_delay(i.real, i.imag, v_s, mid, we, None)
    assert est.delay == pytest.approx(d, abs=0.15), est


@pytest.mark.parametrize("d", [0.0, 1.0])
def test_im_delay_in_the_stationary_frame(d):
    """The stationary-frame estimator on the PMSM drive (its EMF is the unknown a regression
    cannot model: high-passed away)."""
    i, v_s, mid, we = _pm_drive(d, seed=2)
    i_s = i * np.exp(1j * (mid - 0.5 * we * T))
    est = im_delay(i_s, v_s, None, T, f_stator_max=float(np.max(we)) / (2 * np.pi))
    assert est.delay == pytest.approx(d, abs=0.15), est
