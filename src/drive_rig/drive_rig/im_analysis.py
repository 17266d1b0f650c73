"""Findings of the induction-motor experiments of seed 000 (Figs. 11-13), from the recording.

Registered in :data:`drive_rig.analysis._ANALYSES` under the keys the scenarios name
(``im_steady_state``, ``im_load_step``, ``im_acceleration``; Figs. 10-13). Everything is computed from the bag (measured speed
``shaft.velocity``, reference ``speed_reference``, the controller's ``rfoc_currents`` and
``load_torque_estimate``), never from the simulation state.
"""

from __future__ import annotations

import math

import numpy as np

RPM = 2.0 * math.pi / 60.0


def _window(t, y, t0, t1):
    m = (t >= t0) & (t < t1)
    return t[m], y[m]


def _reference(rec, t):
    ref = rec.topic("speed_reference")
    return np.interp(t, ref.t, ref.velocity)


def smooth_speed(t: np.ndarray, theta: np.ndarray, w_meas: np.ndarray, window: float = 0.02) -> np.ndarray:
    """Speed [rad/s] from the encoder angle: the slope of a least-squares straight line through
    the samples of a centred ``window`` [s] (Savitzky-Golay first derivative, order 1).

    The shaft's own speed ``w_meas`` is the encoder count over a trailing 20 ms window (1024
    counts: 0.31 rad/s = 3 r/min steps) and lags a ramp by half the window. The fitted slope
    has no lag and averages the angle's quantisation over the ``2 h + 1`` samples of the
    window instead of taking it twice at the ends: with the count error uniform within one
    count ``q``, the slope's standard error is ``q / sqrt(12 sum k^2 dt^2)`` (k = -h..h): on
    the IM rig's 1024 counts at 5 kHz 0.06 r/min rms at a constant 1000 r/min, 0.2-0.35 r/min
    on the 80 rad/s^2 ramp of Fig. 11 (where the counts per sample pass through simple
    ratios and the count errors correlate), against 1.2-1.4 r/min of the end-point
    difference, so the tracking error and its oscillation are resolved below the sensor's
    3 r/min step (``tests/unit/test_im_acceleration.py``).

    Parameters
    ----------
    t : ndarray
        Sample times [s], uniformly spaced (the rig's fixed period).
    theta : ndarray
        Encoder angle [rad] (counted, unwrapped).
    w_meas : ndarray
        The shaft's own speed [rad/s]; kept in the first and last half windows.
    window : float
        Fit window [s].

    Returns
    -------
    ndarray
        Speed [rad/s]."""
    w = np.array(w_meas, dtype=float)
    if len(t) < 3:
        return w
    dt = float(np.median(np.diff(t)))
    h = max(1, int(round(0.5 * window / dt)))
    if len(t) > 2 * h:
        k = np.arange(-h, h + 1, dtype=float)
        w[h:-h] = np.correlate(np.asarray(theta, dtype=float), k / (dt * np.sum(k * k)), mode="valid")
    return w


def oscillation(t: np.ndarray, e: np.ndarray) -> float:
    """RMS of ``e`` about its least-squares straight line over the window (same unit as ``e``)."""
    if len(t) < 3:
        return math.nan
    c = np.polyfit(t - t[0], e, 1)
    return float(np.sqrt(np.mean((e - np.polyval(c, t - t[0])) ** 2)))


def load_step_findings(rec, t_on: float, t_off: float, speed: float, load: float,
                       t_rise: float = 0.0) -> dict:
    """Seed 000 §VI.D: speed error while the bank is on and after its release; ``i_q`` measured vs
    simulated (Fig. 13); the load-torque estimate against the dynamo's torque.

    Returns speeds in r/min (``*_rpm``), currents in A, torques in N m, times in s.
    """
    shaft = rec.topic("shaft")
    t, w = shaft.t, shaft.velocity
    e = (w - speed) / RPM
    t_end = float(t[-1])
    _, e_on = _window(t, e, t_on, t_off)
    _, e_off = _window(t, e, t_off, t_end + 1.0)
    i_peak_off = int(np.argmax(np.abs(e_off))) if len(e_off) else 0
    # recovery: last time after the release the error is outside 2 r/min
    t_off_w, _ = _window(t, e, t_off, t_end + 1.0)
    out_band = t_off_w[np.abs(e_off) > 2.0]
    d = {"target_rpm": speed / RPM, "load": load, "t_on": t_on, "t_rise": t_rise, "t_off": t_off,
         "max_error_on_rpm": float(np.max(np.abs(e_on))) if len(e_on) else math.nan,
         "max_error_release_rpm": float(np.abs(e_off[i_peak_off])) if len(e_off) else math.nan,
         "t_max_error_release": float(t_off_w[i_peak_off]) if len(e_off) else math.nan,
         "recovery_2rpm_s": float(out_band[-1] - t_off) if len(out_band) else 0.0}
    d["max_error_rpm"] = float(np.nanmax([d["max_error_on_rpm"], d["max_error_release_rpm"]]))
    if rec.has("rfoc_currents"):
        rc = rec.topic("rfoc_currents")
        ok = np.isfinite(rc.x) & np.isfinite(rc.y) & (rc.t > 0.5)
        diff = rc.x[ok] - rc.y[ok]
        tt = rc.t[ok]
        t_held = t_on + t_rise + min(0.5, 0.5 * (t_off - t_on - t_rise))
        held = (tt > t_held) & (tt < t_off)
        d["iq_meas_held"] = float(np.mean(rc.x[ok][held])) if np.any(held) else math.nan
        d["iq_sim_held"] = float(np.mean(rc.y[ok][held])) if np.any(held) else math.nan
        d["iq_diff_rms"] = float(np.sqrt(np.mean(diff ** 2)))
        d["iq_diff_max"] = float(np.max(np.abs(diff)))
    if rec.has("load_torque_estimate") and rec.has("load_torque_command"):
        est, cmd = rec.topic("load_torque_estimate"), rec.topic("load_torque_command")
        t_held = t_on + t_rise + min(0.5, 0.5 * (t_off - t_on - t_rise))
        m = (est.t > t_held) & (est.t < t_off)
        c = (cmd.t > t_held) & (cmd.t < t_off)
        if np.any(m) and np.any(c):
            d["T_L_est_held"] = float(np.mean(est.torque_z[m]))
            d["T_load_held"] = float(np.mean(cmd.torque_z[c]))
    return d


def _max_abs(e: np.ndarray) -> float:
    return float(np.max(np.abs(e))) if len(e) else math.nan


def acceleration_findings(rec, t0: float, t1: float, speed: float) -> dict:
    """Seed 000 §VI.C: tracking error ``w - w*`` during the ramp and after it, and the
    oscillation (RMS about the trend) at the start ``[t0, t0 + 0.4]`` and at the end of the
    ramp ``[t1, t1 + 0.6]``; speeds in r/min, ``w`` from the encoder angle
    (:func:`smooth_speed`). ``max_error_start_rpm``: the largest error in the start window
    (the breakaway); ``est_error_max_rpm``: the largest ``|w_est - w|`` of the controller's
    simulated motor over the ramp and the 0.6 s after it. Only the samples with a centred fit
    count (not the first and last 10 ms of the run); windows the run does not reach give NaN."""
    shaft = rec.topic("shaft")
    window = 0.02
    w = smooth_speed(shaft.t, shaft.position, shaft.velocity, window)
    fit = (shaft.t >= shaft.t[0] + 0.5 * window) & (shaft.t <= shaft.t[-1] - 0.5 * window)
    t, w = shaft.t[fit], w[fit]
    e = (w - _reference(rec, t)) / RPM
    _, e_ramp = _window(t, e, t0, t1)
    _, e_after = _window(t, e, t1, t1 + 0.6)
    ts, es = _window(t, e, t0, t0 + 0.4)
    te, ee = _window(t, e, t1, t1 + 0.6)
    t_start = t[(t > t0) & (np.abs(w) > 1e-9)]
    after = t >= t1
    d = {"rms_error_ramp_rpm": float(np.sqrt(np.mean(e_ramp ** 2))) if len(e_ramp) else math.nan,
         "max_error_ramp_rpm": _max_abs(e_ramp),
         "max_error_start_rpm": _max_abs(es),
         "max_error_after_rpm": _max_abs(e_after),
         "overshoot_rpm": float(np.max(w[after]) / RPM - speed / RPM) if np.any(after) else math.nan,
         "oscillation_start_rpm": oscillation(ts, es),
         "oscillation_end_rpm": oscillation(te, ee),
         "t_breakaway": float(t_start[0]) if len(t_start) else math.nan}
    if rec.has("current_reference"):
        cr = rec.topic("current_reference")
        m = (cr.t >= max(t0, t[0])) & (cr.t < t1 + 0.6) & (cr.t <= t[-1])
        d["est_error_max_rpm"] = _max_abs(cr.z[m] - np.interp(cr.t[m], t, w)) / RPM
    return d


def window_speed(t: np.ndarray, theta: np.ndarray, window: float):
    """Mean speed [rad/s] over consecutive windows of ``window`` seconds from the encoder angle
    (exact mean up to one count: 2 pi/1024/window). Returns ``(t_mid, omega)``."""
    edges = np.arange(t[0], t[-1], window)
    if len(edges) < 2:
        return np.array([]), np.array([])
    th = np.interp(edges, t, theta)
    return 0.5 * (edges[1:] + edges[:-1]), np.diff(th) / window


def steady_state_findings(rec, speed: float, t_settled: float, time_scale: float = 1.0) -> dict:
    """Seed 000 §VI.B: the speed error while the motor heats, its drift, and the temperatures.

    The speed is the encoder angle's mean over windows of 1/200 of the run (at least 0.05 s).
    ``error_start``: the first window after ``t_settled``; ``error_end``: the mean over the last
    5 % of the run; ``drift = error_end - error_start`` [r/min]. Temperatures [degC]: the
    plant's (``temperature_*``) and the estimator's (``im_parameter_estimate``) at the end.
    ``time_scale``: the thermal time scale of the run (times reported also as ``t * scale``).
    """
    shaft = rec.topic("shaft")
    t_end = float(shaft.t[-1])
    win = max(0.05, t_end / 200.0)
    tm, wm = window_speed(shaft.t, shaft.position, win)
    e = (wm - speed) / RPM
    after = tm > t_settled + 0.5 * win
    last = tm > t_end - 0.05 * t_end
    d = {"window_s": win, "error_start_rpm": float(e[after][0]) if np.any(after) else math.nan,
         "error_end_rpm": float(np.mean(e[last])) if np.any(last) else math.nan,
         "time_scale": time_scale, "duration_equivalent_s": t_end * time_scale}
    d["drift_rpm"] = d["error_end_rpm"] - d["error_start_rpm"]
    d["max_abs_error_rpm"] = float(np.max(np.abs(e[after]))) if np.any(after) else math.nan
    for key, name in (("temperature_stator", "T_stator_end"), ("temperature_rotor", "T_rotor_end")):
        if rec.has(key):
            T = rec.topic(key)
            d[name] = float(np.mean(T.temperature[T.t > t_end - 0.05 * t_end]))
    if rec.has("im_parameter_estimate"):
        est = rec.topic("im_parameter_estimate")
        m = est.t > t_end - 0.05 * t_end
        d["T_stator_est_end"] = float(np.nanmean(est.x[m]))
        d["T_rotor_est_end"] = float(np.nanmean(est.y[m]))
        d["Rr_est_end"] = float(np.nanmean(est.z[m]))
    return d


def _im_steady_state(scenario, rec, t, w, cfg, out):
    d = steady_state_findings(rec, cfg["speed"], cfg["t_settled"], cfg.get("time_scale", 1.0))
    out["metrics"]["im_steady_state"] = d
    out["lines"].append(f"speed error {d['error_start_rpm']:+.2f} r/min after settling, {d['error_end_rpm']:+.2f} "
                        f"r/min at the end (drift {d['drift_rpm']:+.2f} r/min over "
                        f"{d['duration_equivalent_s']:.0f} s of heating); stator / rotor "
                        f"{d.get('T_stator_end', math.nan):.1f} / {d.get('T_rotor_end', math.nan):.1f} degC, "
                        f"estimated {d.get('T_stator_est_end', math.nan):.1f} / "
                        f"{d.get('T_rotor_est_end', math.nan):.1f} degC")


def _im_load_step(scenario, rec, t, w, cfg, out):
    d = load_step_findings(rec, cfg["t_on"], cfg["t_off"], cfg["speed"], cfg["load"], cfg.get("t_rise", 0.0))
    out["metrics"]["im_load_step"] = d
    out["lines"].append(f"load {d['load']:g} N m at {d['target_rpm']:.0f} r/min: max speed error "
                        f"{d['max_error_on_rpm']:.1f} r/min while applied, {d['max_error_release_rpm']:.1f} r/min "
                        f"after the release (seed 000: 16 r/min); back within 2 r/min "
                        f"{d['recovery_2rpm_s']:.3f} s after the release")
    if "iq_meas_held" in d:
        out["lines"].append(f"i_q measured {d['iq_meas_held']:.3f} A vs simulated {d['iq_sim_held']:.3f} A "
                            f"under the load; |difference| rms {d['iq_diff_rms']:.4f} A, max "
                            f"{d['iq_diff_max']:.3f} A")


def _im_acceleration(scenario, rec, t, w, cfg, out):
    d = acceleration_findings(rec, cfg["t0"], cfg["t1"], cfg["speed"])
    out["metrics"]["im_acceleration"] = d
    out["lines"].append(f"ramp tracking: rms {d['rms_error_ramp_rpm']:.2f} r/min, max {d['max_error_ramp_rpm']:.1f} "
                        f"r/min ({d['max_error_start_rpm']:.1f} r/min at the start); after the ramp max "
                        f"{d['max_error_after_rpm']:.1f} r/min, overshoot "
                        f"{d['overshoot_rpm']:.1f} r/min; oscillation (rms about the trend) "
                        f"{d['oscillation_start_rpm']:.2f} r/min at the start, {d['oscillation_end_rpm']:.2f} "
                        f"r/min at the end of the ramp")
    if "est_error_max_rpm" in d:
        out["lines"].append(f"simulated motor's speed vs measured: max |difference| {d['est_error_max_rpm']:.1f} r/min")


def register(analyses: dict) -> None:
    """Add this module's analyses to ``drive_rig.analysis._ANALYSES``."""
    analyses["im_load_step"] = _im_load_step
    analyses["im_acceleration"] = _im_acceleration
    analyses["im_steady_state"] = _im_steady_state
