"""Space-vector transforms shared by the three-phase plants, controllers, estimators and
the diagnosis (amplitude-invariant; scalars or numpy arrays alike).

``(alpha, beta) = clarke(a, b, c)``: ``x_alpha = (2 x_a - x_b - x_c)/3``,
``x_beta = (x_b - x_c)/sqrt(3)`` (the zero sequence is dropped; the contract's ``id``,
``iq`` columns use this scaling). ``park`` rotates a stationary vector into the frame at
angle ``theta`` (rotation by ``-theta``), ``inverse_park`` back.
"""

from __future__ import annotations

import math

import numpy as np

SQRT3 = math.sqrt(3.0)
_HALF_SQRT3 = 0.5 * SQRT3


def _cos_sin(theta):
    if isinstance(theta, (float, int)):
        return math.cos(theta), math.sin(theta)
    return np.cos(theta), np.sin(theta)


def clarke(a, b, c):
    """Amplitude-invariant Clarke transform ``(alpha, beta)`` of phase quantities."""
    return (2.0 * a - b - c) / 3.0, (b - c) / SQRT3


def inverse_clarke(x_alpha, x_beta):
    """Phase quantities ``(a, b, c)`` of an ``(alpha, beta)`` vector (zero sequence 0)."""
    h = _HALF_SQRT3 * x_beta
    return x_alpha, -0.5 * x_alpha + h, -0.5 * x_alpha - h


def park(x_alpha, x_beta, theta):
    """``(d, q)`` of a stationary vector in the frame at angle ``theta`` [rad]."""
    c, s = _cos_sin(theta)
    return c * x_alpha + s * x_beta, -s * x_alpha + c * x_beta


def inverse_park(x_d, x_q, theta):
    """``(alpha, beta)`` of a ``(d, q)`` vector of the frame at angle ``theta`` [rad]."""
    c, s = _cos_sin(theta)
    return c * x_d - s * x_q, s * x_d + c * x_q
