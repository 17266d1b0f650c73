"""Compiled per-sample logic of the protection (numba ``@njit``, IEEE arithmetic).

The one implementation of the energy meter's law (:mod:`drive_protection.energy_meter`, seed
000 section IV) and of the supervisor's per-sample checks and decision
(:mod:`drive_protection.supervisor`: non-finite and overspeed trips, meter, output
selection) and of the status-publication rule of its stage. The Python classes validate,
word the messages and run the wall-clock watchdog (never part of a composed run); the
fused composed run (:mod:`drive_rig.fused`) calls the same kernels. No ``fastmath``;
``cache=True``.

Trip codes (:data:`TRIP_CODES`): 0 none, 1 energy meter (not latched), 2 overspeed, 3-5 a
non-finite ``i_a`` / ``omega_m`` / ``v_cmd``; the Python side gives further codes to the
watchdog's keys. Output kinds of :func:`supervisor_decide`: :data:`OUT_LATCHED`,
:data:`OUT_METER`, :data:`OUT_WARN`, :data:`OUT_OK`.
"""

from __future__ import annotations

import math

import numba

jit = numba.njit(cache=True, error_model="numpy")

TRIP_NONE, TRIP_METER, TRIP_OVERSPEED, TRIP_NAN_I, TRIP_NAN_OMEGA, TRIP_NAN_V = 0, 1, 2, 3, 4, 5
TRIP_CODES = {None: TRIP_NONE, "energy_meter": TRIP_METER, "overspeed": TRIP_OVERSPEED,
              "nan:i_a": TRIP_NAN_I, "nan:omega_m": TRIP_NAN_OMEGA, "nan:v_cmd": TRIP_NAN_V}
OUT_LATCHED, OUT_METER, OUT_WARN, OUT_OK = 0, 1, 2, 3


@jit
def meter_step(E, tripped, i, dt, Ir2, E_max, E_threshold, release):
    """Energy meter over one period (seed 000 section IV): ``E = clip(E + (i^2 - I_r^2) Ts,
    0, E_max)``; trips at ``E >= E_threshold``, releases at ``E <= release``.

    Returns ``(E [A^2 s], tripped)``."""
    E = E + (i * i - Ir2) * dt
    if E < 0.0:
        E = 0.0
    elif E > E_max:
        E = E_max
    if tripped:
        if E <= release:
            tripped = False
    elif E >= E_threshold:
        tripped = True
    return E, tripped


@jit
def supervisor_checks(latch, i_a, omega_m, v_cmd, has_v_cmd, omega_max):
    """Latching checks 1-2 of the supervisor: the first non-finite of ``i_a``, ``omega_m``,
    ``v_cmd`` (when ``has_v_cmd``), then ``|omega_m| > omega_max``; ``latch`` is kept once set.

    Returns the latch code (:data:`TRIP_CODES`)."""
    if latch != TRIP_NONE:
        return latch
    if not math.isfinite(i_a):
        return TRIP_NAN_I
    if not math.isfinite(omega_m):
        return TRIP_NAN_OMEGA
    if has_v_cmd and not math.isfinite(v_cmd):
        return TRIP_NAN_V
    if abs(omega_m) > omega_max:
        return TRIP_OVERSPEED
    return TRIP_NONE


@jit
def supervisor_decide(latch, E, m_tripped, i_a, dt, Ir2, E_max, E_threshold, release,
                      I_rated, i_transient, warn_fraction):
    """Meter step on ``|i_a|`` (when ``dt > 0`` and ``i_a`` is finite) and the decision.

    Returns
    -------
    tuple
        ``(E, m_tripped, i_limit [A], enable, meter_fraction, level, kind)``; ``kind`` is
        :data:`OUT_LATCHED` (safe state), :data:`OUT_METER` (meter tripped, limit rated),
        :data:`OUT_WARN` (meter above ``warn_fraction``) or :data:`OUT_OK`.
    """
    if dt > 0.0 and math.isfinite(i_a):
        E, m_tripped = meter_step(E, m_tripped, abs(i_a), dt, Ir2, E_max, E_threshold, release)
    frac = E / E_threshold
    if latch != TRIP_NONE:
        return E, m_tripped, 0.0, False, frac, 2, OUT_LATCHED
    if m_tripped:
        return E, m_tripped, I_rated, True, frac, 1, OUT_METER
    if frac >= warn_fraction:
        return E, m_tripped, i_transient, True, frac, 1, OUT_WARN
    return E, m_tripped, i_transient, True, frac, 0, OUT_OK


@jit
def status_due(level, code, last_level, last_code, t_ns, next_ns):
    """The stage publishes its status on a change of ``(level, code)`` or once ``t_ns``
    reaches ``next_ns`` (every ``status_period``)."""
    return level != last_level or code != last_code or t_ns >= next_ns


@jit
def current_vector_amplitude(ia, ib, ic):
    """Amplitude of the three-phase current vector ``sqrt(2/3 (ia^2 + ib^2 + ic^2))`` [A]
    (amplitude-invariant: equals ``|i_dq|``), what the energy meter integrates on the IM rig
    (:func:`drive_protection.supervisor_stage.current_magnitude`)."""
    return math.sqrt((2.0 / 3.0) * (ia * ia + ib * ib + ic * ic))
