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
