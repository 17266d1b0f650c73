"""The recording's voltage-reference delay, estimated from the recording itself (issue 11).

A DSP drive samples the currents and the angle at the start of control period ``j`` and
applies the voltage reference computed from them later: one period of computation delay is
usual, plus the PWM hold; the rig's own plants apply it at once. The contract's
``voltage_ref_delay`` ``d`` is the time, in control periods ``T_c``, from a row's sample
instant to the start of the application of that row's reference. The comparison needs the
voltage applied on average over each interval ``[t_k, t_k+1]`` of the recording's rows.

Rows every control period (``N = 1``): the reference in force over ``[t_k, t_k+1]`` is row
``k - m - 1``'s for the first fraction ``f`` of the period and row ``k - m``'s for the rest
(``d = m + f``), so the period's average is ``(1 - f) v_ref[k - m] + f v_ref[k - m - 1]``:
the rows' linear interpolant at ``k - d``. Rows every ``N`` control periods (decimated
logging: a drive controlling at 10-16 kHz logs at 2-5 kHz) carry one reference in ``N``; if
the references vary smoothly between rows (a current loop well below the logging rate), the
average over the row interval of the ``N`` references in force is the interpolant at the
mean of their computation instants, ``k + (N - 1) / (2 N) - d / N``. Both are
:func:`delayed` at the row delay ``delta = d / N - (N - 1) / (2 N)`` (``N = 1``: ``delta = d``),
which can be negative (a decimated row's interval holds references computed after its own).
Applied voltages logged as period averages have a convention of their own (the rig stamps
the average over ``[t_k-1, t_k]`` at ``t_k``: ``delta = -1``), estimated the same way.

A residual that this convention explains must never be named as physics, so the delay is
fitted before any effect: for each ``d`` on a grid, the current change over each period is
regressed on the period's average voltage ``v(d)`` and the states that shape the current
dynamics (the machine's own electrical-equation structure with every coefficient free, so a
detuned nominal model does not bias it), and ``d`` minimises the residual sum of squares
(a profile likelihood; the uncertainty is the half-width where ``N_eff / 2 ln RSS`` rises
by 1/2, ``N_eff`` the sample count corrected for the residual's lag-1 autocorrelation):

* DC: ``di = a v(d) + b i + c omega + e sgn(i) + g``;
* PMSM, rotor frame, each axis on its own: ``di_d = a v_d(d) + b i_d + c omega_e i_q + e s_d + g``,
  ``di_q = a v_q(d) + b i_q + c omega_e i_d + h omega_e + e s_q + g`` (``s`` the dead-time
  vector of the phase-current signs);
* induction machine, stationary frame: the rotor-flux EMF is unknown to a regression, so
  target and regressors are first high-passed (zero phase) above the stator frequency:
  ``di = a v(d) + b i + e s``, complex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: row delays searched [rows]: -1 .. 2.5 (a DSP drive's computation delay + PWM hold of up to
#: 2.5 periods; negative for decimated rows and for applied voltages stamped at their end)
GRID = np.round(np.arange(-1.0, 2.5001, 0.05), 4)


def row_delay(d_periods: float, rows_per_period: float) -> float:
    """Row delay ``delta`` [rows] of a reference delay ``d`` [control periods] for rows every
    ``N = 1 / rows_per_period`` control periods (module docstring)."""
    N = 1.0 / rows_per_period
    return d_periods / N - (N - 1.0) / (2.0 * N)


def period_delay(delta_rows: float, rows_per_period: float) -> float:
    """Inverse of :func:`row_delay`: ``d = N delta + (N - 1) / 2`` [control periods]."""
    N = 1.0 / rows_per_period
    return N * delta_rows + (N - 1.0) / 2.0


@dataclass
class DelayEstimate:
    """Result of :func:`estimate_voltage_delay`."""

    delay: float          # [rows]: periods of the recording's own grid
    sd: float             # one-sigma uncertainty [rows]
    grid: np.ndarray
    cost: np.ndarray      # N_eff / 2 ln RSS(d) - min
    method: str

    def as_json(self, rows_per_period: float = 1.0) -> dict:
        """In control periods (``rows_per_period``: rows per control period, <= 1)."""
        return {"voltage_ref_delay": round(period_delay(self.delay, rows_per_period), 4),
                "voltage_ref_delay_sd": round(self.sd / rows_per_period, 4),
                "voltage_ref_delay_rows": round(self.delay, 4),
                "voltage_ref_delay_method": self.method}


def delayed(v: np.ndarray, d: float) -> np.ndarray:
    """Average voltage in force over each row interval ``[t_k, t_k+1]`` for row delay ``d``
    [rows, may be negative]: the rows' linear interpolant at ``k - d`` (module docstring),
    held at the ends."""
    n = len(v)
    if n < 2:
        return np.array(v, copy=True)
    x = np.clip(np.arange(n) - d, 0.0, n - 1.0)
    j = np.minimum(np.floor(x).astype(int), n - 2)
    f = (x - j).reshape((-1,) + (1,) * (np.ndim(v) - 1))
    return (1.0 - f) * v[j] + f * v[j + 1]


def _lstsq_rss(X: np.ndarray, z: np.ndarray, w: np.ndarray) -> tuple[float, np.ndarray]:
    Xw, zw = X[w], z[w]
    scale = np.sqrt(np.mean(np.abs(Xw) ** 2, axis=0))
    scale[scale == 0] = 1.0
    coef, *_ = np.linalg.lstsq(Xw / scale, zw, rcond=None)
    r = zw - (Xw / scale) @ coef
    return float(np.sum(np.abs(r) ** 2)), r


def _profile(build_X, z_list, w: np.ndarray, grid) -> tuple[np.ndarray, list]:
    """``sum_axes N_eff/2 ln RSS(d)`` over the grid, and the residuals at each d."""
    costs, resid = [], []
    for d in grid:
        c, rs = 0.0, []
        for X, z in zip(build_X(d), z_list):
            rss, r = _lstsq_rss(X, z, w)
            c += 0.5 * np.sum(w) * math.log(max(rss, 1e-300))
            rs.append(r)
        costs.append(c)
        resid.append(rs)
    return np.array(costs), resid


def _n_eff_factor(resid: list) -> float:
    """(1 - rho) / (1 + rho) of the residuals' lag-1 autocorrelation (at least 0.02)."""
    rhos = []
    for r in resid:
        r = np.asarray(r)
        if len(r) < 3:
            continue
        a = np.real(np.vdot(r[:-1], r[1:])) / max(np.real(np.vdot(r, r)), 1e-300)
        rhos.append(a)
    rho = float(np.clip(np.mean(rhos) if rhos else 0.0, -0.9, 0.98))
    return max((1.0 - rho) / (1.0 + rho), 0.02)


def _result(grid, cost, resid, method) -> DelayEstimate:
    k = int(np.argmin(cost))
    d = float(grid[k])
    if 0 < k < len(grid) - 1:      # parabola through the minimum and its neighbours
        c0, c1, c2 = cost[k - 1], cost[k], cost[k + 1]
        den = c0 - 2 * c1 + c2
        if den > 0:
            d += 0.5 * (c0 - c2) / den * (grid[1] - grid[0])
    fac = _n_eff_factor(resid[k])
    rel = (cost - cost[k]) * fac
    # half-width of the interval where the corrected cost is within 1/2 of its minimum
    inside = grid[rel <= 0.5]
    sd = max(0.5 * (inside.max() - inside.min()), 0.5 * (grid[1] - grid[0])) if len(inside) else float("nan")
    return DelayEstimate(delay=float(d), sd=float(sd), grid=np.asarray(grid), cost=rel, method=method)


def _highpass(x: np.ndarray, f_cut: float, dt: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt
    wn = min(max(f_cut * 2.0 * dt, 1e-4), 0.9)
    sos = butter(2, wn, btype="high", output="sos")
    return sosfiltfilt(sos, x, axis=0)


def _usable(n: int, margin: int = 8) -> np.ndarray:
    w = np.ones(n, bool)
    w[:margin] = w[-margin:] = False
    return w


def dc_delay(i: np.ndarray, v_ref: np.ndarray, omega: np.ndarray, grid=GRID) -> DelayEstimate:
    """The DC drive's delay [rows] from the armature current, reference and mean speed per
    period (module docstring)."""
    n = len(i)
    di = np.concatenate([np.diff(i), [0.0]])
    i_m = np.concatenate([0.5 * (i[1:] + i[:-1]), i[-1:]])
    sg = np.tanh(i_m / max(0.02 * np.percentile(np.abs(i), 95), 1e-6))
    w = _usable(n)

    def build(d):
        return [np.column_stack([delayed(v_ref, d), i_m, omega, sg, np.ones(n)])]
    cost, resid = _profile(build, [di], w, grid)
    return _result(grid, cost, resid, "least squares of the armature current change per period "
                   "on the delayed reference, current, speed, current sign (all coefficients free)")


def _sign_vector(i_abc: np.ndarray | None, n: int) -> np.ndarray:
    """Stationary-frame dead-time vector of the phase-current signs (complex), 0 if unknown."""
    if i_abc is None:
        return np.zeros(n, complex)
    s = np.tanh(i_abc / max(0.02 * np.percentile(np.abs(i_abc), 95), 1e-6))
    al = (2 * s[:, 0] - s[:, 1] - s[:, 2]) / 3.0
    be = (s[:, 1] - s[:, 2]) / math.sqrt(3.0)
    return al + 1j * be


def pmsm_delay(i_d: np.ndarray, i_q: np.ndarray, v_s_ref: np.ndarray, theta_e_mid: np.ndarray,
               omega_e: np.ndarray, i_abc: np.ndarray | None, grid=GRID) -> DelayEstimate:
    """The PMSM drive's delay [rows]: ``v_s_ref`` the stationary-frame reference per row
    (complex), turned into the rotor frame at each period's mid angle after the delay."""
    n = len(i_d)
    rot = np.exp(-1j * theta_e_mid)
    did = np.concatenate([np.diff(i_d), [0.0]])
    diq = np.concatenate([np.diff(i_q), [0.0]])
    id_m = np.concatenate([0.5 * (i_d[1:] + i_d[:-1]), i_d[-1:]])
    iq_m = np.concatenate([0.5 * (i_q[1:] + i_q[:-1]), i_q[-1:]])
    s_dq = _sign_vector(i_abc, n) * rot
    w = _usable(n)
    one = np.ones(n)

    def build(d):
        v = delayed(v_s_ref, d) * rot
        return [np.column_stack([v.real, id_m, omega_e * iq_m, s_dq.real, one]),
                np.column_stack([v.imag, iq_m, omega_e * id_m, omega_e, s_dq.imag, one])]
    cost, resid = _profile(build, [did, diq], w, grid)
    return _result(grid, cost, resid, "least squares of the dq current changes per period on the "
                   "delayed reference (rotor frame), currents, cross-coupling, EMF, dead-time vector "
                   "(all coefficients free)")


def im_delay(i_s: np.ndarray, v_s_ref: np.ndarray, i_abc: np.ndarray | None, dt: float,
             f_stator_max: float, grid=GRID) -> DelayEstimate:
    """The induction-machine drive's delay [rows] in the stationary frame (complex ``i_s``,
    ``v_s_ref``), above ``f_cut = max(300 Hz, 5 f_stator_max)`` (at most 0.05 / dt)."""
    n = len(i_s)
    f_cut = min(max(300.0, 5.0 * f_stator_max), 0.05 / dt)
    di = np.concatenate([np.diff(i_s), [0.0]])
    i_m = np.concatenate([0.5 * (i_s[1:] + i_s[:-1]), i_s[-1:]])
    s = _sign_vector(i_abc, n)
    hp = lambda x: _highpass(x.real, f_cut, dt) + 1j * _highpass(x.imag, f_cut, dt)  # noqa: E731
    z = hp(di)
    base = np.column_stack([hp(i_m), hp(s)])
    w = _usable(n, margin=max(8, int(2.0 / (f_cut * dt))))

    def build(d):
        return [np.column_stack([hp(delayed(v_s_ref, d)), base])]
    cost, resid = _profile(build, [z], w, grid)
    return _result(grid, cost, resid, f"least squares of the stator current change per period on the "
                   f"delayed reference, current and dead-time vector, high-passed above {f_cut:.0f} Hz "
                   f"(complex, stationary frame)")
