"""Re-simulation of the nominal and the updated plant by multiple shooting.

Why multiple shooting (and not one long simulation): the plant is driven by the recorded
inputs (voltages through the nominal converter, load-torque command through the nominal load
lag) and by the measured states where a term needs them (speed in the back-EMF, angle in
cogging and flux harmonics, current in the sign terms); a single open-loop simulation of a
speed-controlled drive drifts off within a fraction of a second (an integrator with a small
torque error), and what the controller did to correct the real drive would then dominate the
comparison. Cutting the record into short windows, each started from the measured state
(its initial angle, speed and current fitted to the window, as shooting nodes), keeps the
prediction error a property of the *plant* model over a known horizon: ``H_I`` for the
currents (a few electrical time constants), ``H_THETA`` for the angle (long enough for a
torque error to show as angle, short against the speed loop's correction).

Inside a window the state obeys ``c x' = g(measured) - Phi theta`` (the equations of
:mod:`drive_diagnosis.equations` with the fitted effects); its prediction error is the
running integral of the unfiltered equation residual ``eps = y - Phi theta``:

    currents:  e_i(t) = -(1/L) int eps_E dt            (minus the window's fitted initial value)
    angle:     e_theta(t) = -(1/J) int int eps_M dt dt  (minus the fitted initial angle and speed)
    speed:     e_omega = the encoder-window difference of e_theta
"""

from __future__ import annotations

import numpy as np

H_I = 2e-3
H_THETA = 0.04


def _windows(n: int, h: int):
    for s in range(0, n - h + 1, h):
        yield s, s + h


def prediction_errors(ctx, eq, eps: np.ndarray, coef: float, mask: np.ndarray) -> dict:
    """Shooting prediction errors of ``eq``'s signal, per window, on samples in ``mask``.

    Returns ``{"signal": e (NaN outside used windows), ...}`` for the current/angle (and speed).
    """
    dt = ctx.sig.dt
    n = ctx.sig.n
    usable = mask & eq.mask
    out = {}
    if eq.order == 0:
        e = np.full(n, np.nan)
        e[usable] = eps[usable]
        out[eq.signal] = e
        return out
    if eq.order == 1:
        h = max(int(round(H_I / dt)), 5)
        e = np.full(n, np.nan)
        for s, f in _windows(n, h):
            if not usable[s:f].all():
                continue
            x = -np.concatenate([[0.0], np.cumsum(eps[s:f - 1])]) * dt / coef
            e[s:f] = x - x.mean()
        out[eq.signal] = e
        return out
    h = max(int(round(H_THETA / dt)), 20)
    e = np.full(n, np.nan)
    ew = np.full(n, np.nan)
    N = max(1, int(round(ctx.spec.sensors.speed_window / dt)))
    for s, f in _windows(n, h):
        if not usable[s:f].all():
            continue
        x = -np.concatenate([[0.0], np.cumsum(np.cumsum(eps[s:f - 1]))]) * dt * dt / coef
        tt = np.arange(f - s)
        A = np.stack([np.ones_like(tt), tt], 1).astype(float)
        c, *_ = np.linalg.lstsq(A, x, rcond=None)
        x = x - A @ c
        e[s:f] = x
        w = np.full(f - s, np.nan)
        w[N:] = (x[N:] - x[:-N]) / (N * dt)
        ew[s:f] = w
    out["theta_m"] = e
    out["omega_m"] = ew
    return out


def signal_of(ctx, name: str) -> np.ndarray | None:
    s = ctx.sig
    return {"ia": s.i_a, "id": s.i_d, "iq": s.i_q, "theta_m": s.theta_m, "omega_m": s.omega_m,
            "i0": None if s.i_abc is None else s.i_abc.sum(axis=1) / 3.0}.get(name)


def _scale(ctx, sname: str, ok: np.ndarray) -> float:
    """The NRMSE denominator: the signal's standard deviation on the used samples (for
    ``theta_m`` its deviation from constant speed within the windows)."""
    x = signal_of(ctx, sname)
    if x is None:
        return 1.0
    if sname != "theta_m":
        return float(np.std(x[ok]))
    h = max(int(round(H_THETA / ctx.sig.dt)), 20)
    dev = []
    for s, f in _windows(ctx.sig.n, h):
        if ok[s:f].all():
            tt = np.arange(f - s)
            c = np.polyfit(tt, x[s:f], 1)
            dev.append(x[s:f] - np.polyval(c, tt))
    return float(np.sqrt(np.mean(np.concatenate(dev) ** 2))) if dev else 1.0


def residual_table(ctx, designs: list, thetas: list, mask: np.ndarray) -> tuple[dict, dict]:
    """Per-signal rms and NRMSE of the shooting prediction errors on ``mask``; and the errors.

    Two bands per signal. ``rms``/``nrmse``: the prediction error in the band the model is
    fitted in, i.e. driven by the equation error through the equation's own state-variable
    filter (Ljung's prefiltered prediction error; the filter is linear and time-invariant, so
    this is the low-passed prediction error): the sensor noise and encoder quantisation above
    the band, which no plant model can predict, are left out. ``rms_wideband``/
    ``nrmse_wideband``: the unfiltered prediction error, whose floor is that measurement noise
    (the encoder count ``q/sqrt 12`` for the angle, the current sensor's noise for the
    currents). ``band_Hz`` is the filter's cut-off.
    """
    table, errs = {}, {}
    for name, eq in ctx.eqs.items():
        eps = eq.y.copy()
        coef = eq.coef
        for d, th in zip(designs, thetas):
            if name not in d.raw:
                continue
            X = d.raw[name]
            for j, pname in enumerate(d.effect.params):
                if pname == eq.deriv_param:
                    coef = coef + th[j]
            eps -= X @ th
        wide = prediction_errors(ctx, eq, eps, coef, mask)
        band = prediction_errors(ctx, eq, eq.filt(eps, ctx.sig.dt), coef, mask)
        for sname, e in band.items():
            ok = np.isfinite(e)
            if ok.sum() < 10:
                continue
            scale = max(_scale(ctx, sname, ok), 1e-300)
            rms = float(np.sqrt(np.mean(e[ok] ** 2)))
            ew = wide[sname]
            rms_w = float(np.sqrt(np.mean(ew[ok] ** 2)))
            table[sname] = {"rms": rms, "nrmse": rms / scale, "rms_wideband": rms_w,
                            "nrmse_wideband": rms_w / scale, "band_Hz": float(eq.f_cut)}
            errs[sname] = e
    return table, errs
