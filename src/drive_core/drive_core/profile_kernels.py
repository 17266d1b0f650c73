"""Compiled evaluation of the time profiles of :mod:`drive_core.profiles` (numba ``@njit``).

A validated profile is encoded once (:func:`drive_core.profiles.Profile.encoded`) as a kind
code, a parameter vector and the ``[t, v]`` points; :func:`profile_value` is the one
implementation of every kind, called by :meth:`drive_core.profiles.Profile.value` and by the
fused composed run (:mod:`drive_rig.fused`). No ``fastmath``; ``cache=True``.

Parameter vectors by kind: constant ``[value]``; step ``[t0, before, after]``; ramp
``[t0, t1, v0, v1]``; steps / pwl: none (the points); pulses ``[t0, period, width, low,
high, count, has_count]``; sine ``[t0, offset, amplitude, frequency, phase]``.
"""

from __future__ import annotations

import numba
import numpy as np

KINDS = ("constant", "step", "ramp", "steps", "pwl", "pulses", "sine")
CONSTANT, STEP, RAMP, STEPS, PWL, PULSES, SINE = range(7)


@numba.njit(cache=True, error_model="numpy")
def profile_value(kind, prm, ts, vs, t):
    """Value of the encoded profile at time ``t`` [s] (profiles module docstring)."""
    if kind == CONSTANT:
        return prm[0]
    if kind == STEP:
        return prm[2] if t >= prm[0] else prm[1]
    if kind == RAMP:
        if t <= prm[0]:
            return prm[2]
        if t >= prm[1]:
            return prm[3]
        return prm[2] + (prm[3] - prm[2]) * (t - prm[0]) / (prm[1] - prm[0])
    if kind == STEPS:
        i = np.searchsorted(ts, t, side="right") - 1     # bisect_right - 1
        return vs[i] if i >= 0 else 0.0
    if kind == PWL:
        if t <= ts[0]:
            return vs[0]
        if t >= ts[-1]:
            return vs[-1]
        i = np.searchsorted(ts, t, side="right") - 1
        return vs[i] + (vs[i + 1] - vs[i]) * (t - ts[i]) / (ts[i + 1] - ts[i])
    if kind == SINE:
        # a periodic disturbance: offset, plus amplitude sin(2 pi f (t - t0) + phase) from t0 on
        if t < prm[0]:
            return prm[1]
        return prm[1] + prm[2] * np.sin(2.0 * np.pi * prm[3] * (t - prm[0]) + prm[4])
    # PULSES
    if t < prm[0]:
        return prm[3]
    n, phase = divmod(t - prm[0], prm[1])
    if prm[6] != 0.0 and n >= prm[5]:
        return prm[3]
    return prm[4] if phase < prm[2] else prm[3]


@numba.njit(cache=True, error_model="numpy")
def load_command(lk, lp, lt, lv, gk, gp, gt, gv, passive, t, omega_m):
    """Load-torque command ``T_L* = load_profile(t) + load_speed_gain(t) omega_m`` [N m] (the
    scenario's dynamo-on-a-resistor-bank emulation, drive_rig.scenario_stage); the speed term
    only when ``passive``."""
    T_L = profile_value(lk, lp, lt, lv, t)
    if passive:
        T_L += profile_value(gk, gp, gt, gv, t) * omega_m
    return T_L
