"""Excitation of a truth-simulator case: speed reference, load torque command, IM flux.

The speed reference is piecewise linear (steps and ramps) through several levels in both
directions, always including low speeds (2-5 % of rated) and reversals through zero; the
load machine's torque command is piecewise constant.  ``slow`` cases stay below 10 % of the
rated speed.  All times in s, speeds in rad/s, torques in N m.
"""

from __future__ import annotations

import numpy as np


def speed_points(rng: np.random.Generator, duration: float, w_r: float, kind: str,
                 t_start: float, w_frac_max: float = 0.9) -> list[tuple[float, float]]:
    """Breakpoints ``(t, w_ref)`` of a piecewise-linear speed reference.

    Parameters
    ----------
    rng : numpy.random.Generator
    duration : float
        Recording length [s].
    w_r : float
        Rated speed [rad/s].
    kind : str
        ``default`` or ``slow``.
    t_start : float
        Zero-speed lead-in [s] (IM: magnetising).
    w_frac_max : float
        Largest level as a fraction of rated speed.

    Returns
    -------
    list of (float, float)
    """
    if kind == "slow":
        must = [0.05, -0.03, 0.08, -0.1, 0.02, -0.05]
        pool = [0.02, 0.03, 0.05, 0.08, 0.1, -0.02, -0.03, -0.05, -0.08, -0.1, 0.0]
    else:
        hi = w_frac_max
        must = [0.6 * hi / 0.9, 0.04, -0.03, -0.5 * hi / 0.9, hi, 0.05, -hi, 0.25]
        pool = [0.3, -0.3, 0.6, -0.6, 0.15, -0.15, 0.04, -0.04, 0.03, -0.02, 0.0, 0.8, -0.8]
        pool = [max(-hi, min(hi, x)) for x in pool]
    order = list(rng.permutation(len(must)))
    levels = [must[i] for i in order]
    pts = [(0.0, 0.0), (t_start, 0.0)]
    t, w = t_start, 0.0
    i = 0
    while t < duration:
        lv = levels[i] if i < len(levels) else float(rng.choice(pool))
        i += 1
        if lv == w:
            continue
        if rng.random() < 0.4:   # step
            t_tr = 0.0
        else:                    # ramp at 0.5 ... 3 rated speeds per second
            t_tr = abs(lv - w) / rng.uniform(0.5, 3.0)
            if kind == "slow":
                t_tr = abs(lv - w) / rng.uniform(0.05, 0.3)
        t_tr = max(t_tr, 1e-6)
        pts.append((t + t_tr, lv * w_r))
        t += t_tr
        hold = rng.uniform(0.4, 1.2)
        pts.append((t + hold, lv * w_r))
        t += hold
        w = lv
    return pts


def load_points(rng: np.random.Generator, duration: float, T_r: float, kind: str,
                t_start: float, heavy: bool = False) -> list[tuple[float, float]]:
    """Switching instants ``(t, T_L*)`` of a piecewise-constant load torque command.

    Parameters
    ----------
    heavy : bool
        Larger loads (thermal cases).
    """
    if heavy:
        vals = [0.5, 0.7, 0.9, -0.5, -0.7, 0.3]
    elif kind == "slow":
        vals = [0.0, 0.1, 0.2, -0.1, -0.2, 0.3]
    else:
        vals = [0.0, 0.0, 0.25, 0.5, -0.25, -0.5, 0.65]
    pts = [(0.0, 0.0)]
    t = t_start + rng.uniform(0.3, 0.8)
    while t < duration:
        pts.append((t, float(rng.choice(vals)) * T_r))
        t += rng.uniform(0.5, 1.5)
    return pts


def flux_points(rng: np.random.Generator, duration: float, psi_r: float,
                ratio: float, vary: bool) -> list[tuple[float, float]]:
    """IM rotor flux reference ``(t, psi_r*)``: constant ``ratio psi_r`` or, with ``vary``,
    steps through 0.55-1.1 of rated (so that main-flux saturation shows)."""
    pts = [(0.0, ratio * psi_r)]
    if vary:
        t = 1.0
        lv = [1.1, 0.6, 1.0, 0.8, 1.1, 0.55, 0.9]
        i = 0
        while t < duration:
            pts.append((t, lv[i % len(lv)] * psi_r))
            i += 1
            t += rng.uniform(0.8, 1.6)
    return pts


def sample_linear(pts, t):
    """Piecewise-linear interpolation of breakpoints at times ``t``."""
    tp = np.array([p[0] for p in pts])
    wp = np.array([p[1] for p in pts])
    return np.interp(t, tp, wp)


def sample_steps(pts, t):
    """Piecewise-constant (zero-order hold) value of switching points at times ``t``."""
    tp = np.array([p[0] for p in pts])
    vp = np.array([p[1] for p in pts])
    idx = np.searchsorted(tp, t, side="right") - 1
    return vp[np.clip(idx, 0, len(vp) - 1)]
