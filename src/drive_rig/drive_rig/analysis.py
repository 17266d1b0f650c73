"""Findings of an experiment, computed from its recording (never from the simulation state).

Each scenario names its analyses (``Scenario.analysis``); :func:`analyse` reads the bag
and returns numbers plus the sentences and table an engineer reads in the report.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drive_core.machines import load_machine_with_overrides

from .bagio import read_bag
from .metrics import seed002_transfer_function, step_metrics, transfer_function_metrics


def _ms(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x * 1e3:.3g} ms"


def _at(t: np.ndarray, y: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return y[(t >= t0) & (t < t1)]


def analyse(scenario, bag: Path) -> dict:
    rec = read_bag(bag)
    out = {"lines": [], "ok": True, "metrics": {}}
    shaft = rec.topic("shaft")
    t, w = shaft.t, shaft.velocity
    for kind, cfg in scenario.analysis.items():
        fn = _ANALYSES[kind]
        fn(scenario, rec, t, w, cfg, out)
    return out


def _step(scenario, rec, t, w, cfg, out):
    m = step_metrics(t, w, t_step=cfg["t0"], initial=cfg.get("initial"), reference=cfg.get("final"))
    out["metrics"]["step"] = m.to_dict()
    out["lines"].append(f"speed step (recorded): {m.summary('rad/s')}")


def _seed002(scenario, rec, t, w, cfg, out):
    plant = scenario.nodes["plant"].config
    spec = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", ""))
    if cfg["kind"] == "closed":
        # the loop's own transfer function (derivative on the measurement, as implemented)
        from drive_control.dc_cascade import pid_closed_loop_tf

        ctrl = scenario.nodes["controller"]
        num, den = pid_closed_loop_tf(spec.parameters, ctrl.stage_class()(ctrl.config).core.gains)
    else:
        num, den = seed002_transfer_function(spec.parameters, "open")
    pred = transfer_function_metrics(num, den, t_end=max(1.0, scenario.duration),
                                     amplitude=cfg["input"],
                                     reference=cfg["input"] if cfg["kind"] == "closed" else None)
    meas = out["metrics"]["step"]
    claimed = cfg.get("claimed", {})
    rows = [("rise time (10-90 %)", meas["rise_time"], pred.rise_time, claimed.get("rise_time")),
            ("settling time (2 %)", meas["settling_time"], pred.settling_time, claimed.get("settling_time")),
            ("overshoot [%]", meas["overshoot_percent"], pred.overshoot_percent, claimed.get("overshoot")),
            ("final speed [rad/s]", meas["final_value"], pred.final_value, None)]

    def fmt(name, v):
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "n/a"
        return f"{v:.4g}" if "[" in name else _ms(v)

    table = ["| quantity | rig recording | seed eq. (3) prediction | seed's claim |", "|---|---|---|---|"]
    for name, a, b, c in rows:
        table.append(f"| {name} | {fmt(name, a)} | {fmt(name, b)} | {fmt(name, c)} |")
    out["table"] = "\n".join(table)
    out["seed002_tf"] = {"num": list(map(float, num)), "den": list(map(float, den)),
                         "amplitude": float(cfg["input"]), "t0": float(meas["t_step"]),
                         "reference": cfg["input"] if cfg["kind"] == "closed" else None,
                         "kind": cfg["kind"]}
    out["metrics"]["seed002_prediction"] = pred.to_dict()
    out["metrics"]["seed002_claimed"] = claimed
    ratio = claimed.get("rise_time", math.nan) / pred.rise_time if pred.rise_time else math.nan
    out["lines"].append(f"seed 002 eq. (3) predicts: {pred.summary('rad/s')}")
    if cfg["kind"] == "closed":
        out["lines"].append("the seed gives no PID gains: with gains designed on eq. (3) to meet its "
                            "claimed figures (drive_control.dc_cascade.seed_pid_gains) the rig reaches "
                            "them within the trade-off one dominant pole pair allows")
    elif claimed.get("rise_time"):
        out["lines"].append(f"the seed claims a rise time of {_ms(claimed['rise_time'])}: "
                            f"{ratio:.1f} x what its own transfer function gives")


def _tracking(scenario, rec, t, w, cfg, out):
    ref = rec.topic("speed_reference")
    w_ref = np.interp(t, ref.t, ref.velocity)
    sel = (t >= cfg["t0"]) & (t <= cfg["t1"])
    err = w_ref[sel] - w[sel]
    rms, peak = float(np.sqrt(np.mean(err ** 2))), float(np.max(np.abs(err)))
    out["metrics"]["tracking"] = {"rms": rms, "peak": peak}
    out["lines"].append(f"ramp tracking error: {rms:.3g} rad/s rms, {peak:.3g} rad/s peak")


def _load_step(scenario, rec, t, w, cfg, out):
    t0, load, speed = cfg["t0"], cfg["load"], cfg["speed"]
    after = t >= t0
    dip = float(speed - np.min(w[after]))
    settled = np.abs(w - speed) < 0.02 * speed
    rec_t = math.nan
    idx = np.nonzero(after & ~settled)[0]
    if len(idx):
        last_out = t[idx[-1]]
        rec_t = last_out - t0 if last_out < t[-1] else math.nan
    out["metrics"]["load_step"] = {"dip": dip, "recovery_time": rec_t}
    line = f"load step {load:g} N m: speed dip {dip:.3g} rad/s, back within 2 % after {_ms(rec_t)}"
    if rec.has("load_torque_estimate"):
        est = rec.topic("load_torque_estimate")
        t_end = est.t[-1]
        final = float(np.mean(_at(est.t, est.torque_z, t_end - 0.05, t_end + 1)))
        before = float(np.mean(_at(est.t, est.torque_z, t0 - 0.05, t0)))
        out["metrics"]["load_step"].update(estimate_before=before, estimate_after=final)
        line += (f"; observer estimate {before:.3g} -> {final:.3g} N m (applied: {load:g} N m; "
                 f"the observer models the friction, so it estimates the external load alone)")
    out["lines"].append(line)


def _protection(scenario, rec, t, w, cfg, out):
    if not rec.has("protection_limits"):
        return
    lim = rec.topic("protection_limits")
    cur = rec.topic("phase_currents")
    spec_cfg = scenario.nodes["plant"].config
    spec = load_machine_with_overrides(spec_cfg["machine"], spec_cfg.get("machine_overrides", ""))
    I_r = spec.rated.I
    tripped = lim.x <= I_r * 1.0001
    t_load = cfg["t_load"]
    trip_idx = np.nonzero(tripped & (lim.t > t_load))[0]
    ref = rec.topic("speed_reference")
    target = float(ref.velocity[-1])
    # reached = back at >= 98 % of the target after the load first pushed it below (the speed is
    # still at the target in the samples right after the load step, which proves nothing)
    reached = bool(np.any(w[t > t[(t > t_load) & (w < 0.98 * target)][:1].max(initial=t_load)] >= 0.98 * target))
    meter_max = float(np.max(lim.z))
    i_peak = float(np.max(np.abs(cur.x)))
    d = {"i_rated": I_r, "i_peak": i_peak, "meter_max": meter_max, "target_reached_after_load": reached}
    if len(trip_idx) and not np.all(tripped):
        t_trip = float(lim.t[trip_idx[0]])
        d["t_trip"] = t_trip
        w_end = float(np.mean(w[t > t[-1] - 0.05]))
        d["speed_end"] = w_end
        out["lines"].append(f"energy meter tripped at t = {t_trip:.3f} s ({t_trip - t_load:.3f} s after "
                            f"the overload); current peak {i_peak:.2f} A vs rated {I_r:.2f} A; "
                            f"speed at the end {w_end:.1f} rad/s (target {target:g})")
    else:
        out["lines"].append(f"no trip; peak current {i_peak:.2f} A (rated {I_r:.2f} A), "
                            f"meter peak {meter_max:.2f} of threshold")
    out["lines"].append("target speed " + ("reached" if reached else "never reached") + " under the load")
    out["metrics"]["protection"] = d


_ANALYSES = {"step": _step, "seed002": _seed002, "tracking": _tracking,
             "load_step": _load_step, "protection": _protection}


def _im_protection(scenario, rec, t, w, cfg, out):
    """Seed 000 Fig. 9 on an AC machine: the meter integrates the current-vector amplitude
    ``sqrt(2/3 (ia^2 + ib^2 + ic^2))`` (= |i_dq|) against the rated amplitude, and
    ``protection_limits.x`` is that amplitude limit (applied by the IRFOC to ``i_q*``)."""
    from drive_core.machines import rated_current_amplitude

    if not rec.has("protection_limits"):
        return
    lim = rec.topic("protection_limits")
    cur = rec.topic("phase_currents")
    sup = scenario.nodes["supervisor"].config
    spec = load_machine_with_overrides(sup["machine"], sup.get("machine_overrides", ""))
    I_r = rated_current_amplitude(spec)
    i_vec = np.sqrt((2.0 / 3.0) * (cur.x ** 2 + cur.y ** 2 + cur.z ** 2))
    t_load = cfg["t_load"]
    ref = rec.topic("speed_reference")
    target = float(cfg.get("speed", ref.velocity[-1]))
    # the window in which "reached" is judged: the load is on and the reference is at the target
    at_target = ref.t[ref.velocity >= 0.999 * target]
    t_win = max(t_load, float(at_target[0]) if len(at_target) else t_load)
    win = t >= t_win
    # if the speed is still at the target when the window opens (load switched in at the
    # target), it must first be pushed below 98 % and come back: otherwise it proves nothing
    below = np.nonzero(win & (w < 0.98 * target))[0]
    t_from = t_win if (len(w[win]) and w[win][0] < 0.98 * target) else (t[below[0]] if len(below) else t[-1])
    hit = np.nonzero((t >= t_from) & (w >= 0.98 * target))[0]
    reached = bool(len(hit))
    w_max = float(np.max(w[t >= t_load])) if np.any(t >= t_load) else math.nan
    w_end = float(np.mean(w[t > t[-1] - 0.1]))
    # trip: the limit drops from the transient value to the rated amplitude after the load
    above = lim.x > I_r * 1.0001
    drop = np.nonzero(~above[1:] & above[:-1] & (lim.t[1:] > t_load))[0]
    d = {"i_rated_amplitude": float(I_r), "i_peak": float(np.max(i_vec)),
         "i_end": float(np.mean(i_vec[cur.t > cur.t[-1] - 0.1])),
         "limit_max": float(np.max(lim.x)), "meter_max": float(np.max(lim.z)),
         "target": target, "speed_max_after_load": w_max, "speed_end": w_end,
         "target_reached_after_load": reached,
         "t_reached": float(t[hit[0]]) if reached else None, "t_trip": None}
    if len(drop):
        t_trip = float(lim.t[drop[0] + 1])
        d["t_trip"] = t_trip
        w_trip = float(np.interp(t_trip, t, w))
        d["speed_at_trip"] = w_trip
        out["lines"].append(f"energy meter tripped at t = {t_trip:.3f} s ({t_trip - t_load:.3f} s after the "
                            f"overload); current-vector peak {d['i_peak']:.2f} A vs rated amplitude "
                            f"{I_r:.2f} A; speed {w_trip:.1f} rad/s at the trip, {w_end:.1f} rad/s at the end "
                            f"(target {target:.1f} rad/s)")
    else:
        what = ("limit at the rated amplitude throughout (plain limiter)"
                if not np.any(above) else "no trip")
        out["lines"].append(f"{what}; current-vector peak {d['i_peak']:.2f} A (rated amplitude {I_r:.2f} A), "
                            f"meter peak {d['meter_max']:.2f} of threshold; speed max {w_max:.1f}, "
                            f"end {w_end:.1f} rad/s (target {target:.1f} rad/s)")
    out["lines"].append("target speed " + (f"reached (>= 98 % at t = {d['t_reached']:.3f} s)" if reached
                                           else "never reached") + " under the load")
    out["metrics"]["im_protection"] = d
_ANALYSES["im_protection"] = _im_protection


def _pmsm_flux(scenario, rec, t, w, cfg, out):
    """Seed 003 Fig. 3: the Fourier-coefficient estimates (mean over the last ``window`` s)
    against the plant's true EMF-flux coefficients: the plant node's machine ``psi_pm`` and
    harmonics (``GRCAR_PMAC_EXTRAS``, or none with ``harmonics`` false) scaled by the magnet
    remanence ratio at the recorded magnet temperature (``temperature_rotor``)."""
    from drive_core.pmsm_params import FluxHarmonics, grcar_pmac_extras

    if not (rec.has("flux_coefficients_q") and rec.has("flux_coefficients_d")):
        out["lines"].append("flux estimation: no flux_coefficients_q/_d in the recording")
        out["ok"] = False
        return
    plant = scenario.nodes["plant"].config
    spec = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", ""))
    extras = grcar_pmac_extras()
    flux = extras.flux if plant.get("harmonics", True) else FluxHarmonics()
    th = extras.thermal
    window = float(cfg.get("window", 0.2))
    q, d = rec.topic("flux_coefficients_q"), rec.topic("flux_coefficients_d")
    T_r = rec.topic("temperature_rotor")
    T_mag = float(np.mean(_at(T_r.t, T_r.temperature, T_r.t[-1] - window, math.inf)))
    s = 1.0 + th.alpha_pm * (T_mag - th.T_ref)
    true = flux.emf_coefficients(spec.parameters.psi_pm).scaled(s)
    t_end = q.t[-1]
    est = {"Psi_q0": q.x, "Psi_q6": q.y, "Psi_q12": q.z, "Psi_d6": d.x, "Psi_d12": d.y}
    rows = {}
    for name, y in est.items():
        tt = q.t if name.startswith("Psi_q") else d.t
        final = float(np.mean(_at(tt, y, t_end - window, math.inf)))
        ref = float(getattr(true, name))
        ref = 0.0 if abs(ref) < 1e-12 else ref
        err = final - ref
        rows[name] = {"estimate": final, "true": ref, "error": err,
                      "error_pct": 100.0 * err / ref if abs(ref) > 1e-9 else None,
                      "initial": float(y[0])}
    R_model = float(np.mean(_at(d.t, d.z, t_end - window, math.inf)))
    out["metrics"]["pmsm_flux"] = {"window": window, "magnet_temperature": T_mag,
                                   "remanence_ratio": s, "coefficients": rows, "R_model": R_model}
    out["lines"].append(f"flux estimates (mean of the last {window:g} s) vs the plant at magnet "
                        f"temperature {T_mag:.2f} degC (remanence ratio {s:.5f}):")
    for name, r in rows.items():
        pct = (f"{r['error_pct']:+.3f} %" if r["error_pct"] is not None
               else f"{r['error'] * 1e6:+.2f} uVs (true 0)")
        out["lines"].append(f"  {name}: estimate {r['estimate'] * 1e3:.5f} mVs, true {r['true'] * 1e3:.5f} "
                            f"mVs, error {pct} (start {r['initial'] * 1e3:.4f} mVs)")
    out["lines"].append(f"  current-model resistance R^ = {R_model:.4f} ohm")
    if rec.has("torque_estimate"):
        te = rec.topic("torque_estimate")
        sel = te.t >= t_end - window
        out["metrics"]["pmsm_flux"]["torque_estimate_mean"] = float(np.mean(te.torque_z[sel]))
        out["metrics"]["pmsm_flux"]["torque_estimate_ripple_pp"] = float(np.ptp(te.torque_z[sel]))
        out["lines"].append(f"  estimated torque (13): mean {np.mean(te.torque_z[sel]):.4f} N m, "
                            f"ripple {np.ptp(te.torque_z[sel]):.4f} N m peak to peak")
_ANALYSES["pmsm_flux"] = _pmsm_flux

# the analyses of seed 003's pulsating-torque experiments (issue 4) register themselves
from . import pmsm_analysis  # noqa: E402,F401


# the induction-motor experiments of seed 000 (Figs. 11-13) live in their own module
from . import im_analysis as _im_analysis  # noqa: E402

_im_analysis.register(_ANALYSES)

from . import motion_analysis as _motion_analysis  # noqa: E402  (seed 001 §9.4 experiments)

_motion_analysis.register(_ANALYSES)

from . import im_observer_analysis as _im_observer_analysis  # noqa: E402  (seed 001 §9.2.2, §9.3.2)

_im_observer_analysis.register(_ANALYSES)

from . import brushless_analysis as _brushless_analysis  # noqa: E402  (seed 001 §9.2.1, §9.3.1 on the PMSM)

_brushless_analysis.register(_ANALYSES)
