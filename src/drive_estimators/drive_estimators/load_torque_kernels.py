"""Compiled step of the DC load-torque observer (numba ``@njit``, IEEE arithmetic).

The one implementation of the discrete current-form Luenberger observer of
:mod:`drive_estimators.load_torque_observer` (seed 002 eq. (2) with the rig's friction and a
constant-load disturbance model, exact ZOH). :class:`~drive_estimators.load_torque_observer.
LoadTorqueObserver` validates and keeps the state; the fused composed run
(:mod:`drive_rig.fused`) calls the same kernel. No ``fastmath``; ``cache=True``.

Parameter vector ``po`` (:data:`OBSERVER_FIELDS`): ``[Kt, T_coulomb, phi11, phi12, g/J,
l1, l2, omega_eps]``.
"""

from __future__ import annotations

import numba

OBSERVER_FIELDS = ("Kt", "T_coulomb", "p11", "p12", "g1", "l1", "l2", "omega_eps")


@numba.njit(cache=True, error_model="numpy")
def observer_step(w, T, u_prev_i, w_prev, started, i_a, omega_m, po):
    """One period with the (finite) measurements at ``t_k``: current ``i_a`` [A], speed
    ``omega_m`` [rad/s].

    Predict ``x_bar = Phi x + Gamma u`` with ``u = Kt (i_{k-1} + i_k)/2 - T_c sat(w_{k-1}/
    omega_eps)``, correct ``x = x_bar + L (y - w_bar)``; the first call starts at the measured
    speed and ``T_L = 0``.

    Returns
    -------
    tuple
        ``(w_hat [rad/s], T_L_hat [N m], u_prev_i, w_prev, started)``: the new state; the
        estimates belong to ``t_k``.
    """
    if not started:
        w = omega_m
        T = 0.0
    else:
        x = w_prev / po[7]
        sat = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
        u = 0.5 * po[0] * (u_prev_i + i_a) - po[1] * sat
        w_bar = po[2] * w + po[3] * T + po[4] * u
        r = omega_m - w_bar
        w = w_bar + po[5] * r
        T = T + po[6] * r
    return w, T, i_a, omega_m, True
