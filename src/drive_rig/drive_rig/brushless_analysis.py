"""Findings and figures of seed 001's brushless-motor experiments on the PMSM rig (issue 4):
the identification of L and K_e (§9.2.1, experiment 5, Figs. 9-2..9-5) and the sensorless
angle estimators (§9.3.1, Figs. 9-12/9-13), from their recordings.

Analyses (registered into :data:`drive_rig.analysis._ANALYSES`):

* ``pmsm_identification``: the STR and MRAS estimates (``ident_str``, ``ident_mras``) averaged
  over the last ``window`` s against the plant's L (machine file, ``L_d = L_q``) and its K_e =
  ``psi_pm`` times the remanence ratio at the recorded magnet temperature (the fundamental
  EMF flux; the harmonics are zero-mean), their ripple, and the time after which each stays
  within 2 %; the operating point (speed, ``i_q*``).
* ``pmsm_sensorless``: the voltage- and current-model angle estimates against the encoder
  (``wrap(theta_c - p theta_m)``): the speed below which they have not locked (last
  ``|error| > 0.3 rad``), the error during the ramp and in steady state after it, the speed
  estimate's error, and the mean absolute angle error in speed bins. ``estimators`` (a list
  of topic keys) restricts it to those; with ``t_step`` (``pmsm_sensorless_speed_step``, the
  loop closed on the estimate) the lock and steady-state windows end at the step and the
  speed loop's metrics are added (:func:`_closed_loop`).

Experiment 5 (``python -m drive_rig.brushless_analysis grid OUT_DIR [--png P] [--duration D]``)
runs ``pmsm_identification`` composed over a grid of speed and load (:func:`identification_grid`)
and draws the error maps (:func:`plot_identification_grid`, the seed's Figs. 9-3 and 9-5);
``python -m drive_rig.brushless_analysis sensorless BAG OUT.png`` draws a sensorless run,
``... sensorless-step OUT.png LABEL=BAG ...`` the speed steps of closed-loop runs side by side.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from drive_core.machines import load_machine_with_overrides

#: the grid of experiment 5: mechanical speeds [rad/s] (250, 500, 1000, 2000 r/min) and loads
#: [N m] giving the seed's i_q = 2.6 A and 13 A (k_t = 0.5742 N m/A)
GRID_SPEEDS = (26.18, 52.36, 104.72, 209.44)
GRID_LOADS = (1.49, 7.46)
IDENTIFIERS = (("ident_str", "STR (9.4)"), ("ident_mras", "MRAS (9.5)-(9.9)"))
ESTIMATORS = (("sensorless_voltage_model", "voltage model (9.16)-(9.18)"),
              ("sensorless_current_model", "current model (9.19)-(9.23)"))


def _wrap(x):
    return (np.asarray(x) + math.pi) % (2.0 * math.pi) - math.pi


def _save(fig, out_png) -> Path:
    """Write ``fig`` to ``out_png`` (its folder made) and return the path."""
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def _angle_error(e, sh, p: int):
    """The estimate's electrical angle error ``wrap(theta_c - p theta_m)`` [rad] against the
    encoder, and the measured speed [rad/s], at the estimate's times (``e``, ``sh``: the
    estimator's and the shaft's recorded topics)."""
    th = np.interp(e.t, sh.t, sh.position)
    return _wrap(e.x - p * th), np.interp(e.t, sh.t, sh.velocity)


def _settle_time(t, rel_err, tol=0.02):
    """First time after which ``|rel_err| <= tol`` for good (nan if never)."""
    bad = np.nonzero(np.abs(rel_err) > tol)[0]
    if not len(bad):
        return float(t[0])
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < len(t) else math.nan


def _missing(rec, keys, what: str, out) -> bool:
    """Whether a topic of ``keys`` is not in the recording (then said in ``out``, not ok)."""
    missing = [k for k in keys if not rec.has(k)]
    if missing:
        out["lines"].append(f"{what}: {', '.join(missing)} not in the recording")
        out["ok"] = False
    return bool(missing)


def _plant_machine(scenario):
    """The plant's machine parameters (the truth the estimates are judged against)."""
    plant = scenario.nodes["plant"].config
    return load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).parameters


def _pmsm_identification(scenario, rec, t, w, cfg, out):
    from drive_core.pmsm_params import grcar_pmac_extras

    if _missing(rec, [k for k, _ in IDENTIFIERS], "identification", out):
        return
    P = _plant_machine(scenario)
    th = grcar_pmac_extras().thermal
    window = float(cfg.get("window", 0.2))
    T_r = rec.topic("temperature_rotor")
    T_mag = float(np.mean(T_r.temperature[T_r.t >= T_r.t[-1] - window]))
    s = 1.0 + th.alpha_pm * (T_mag - th.T_ref)
    L_true, Ke_true = P.Lq, s * P.psi_pm
    sel_w = t >= t[-1] - window
    d = {"L_true": L_true, "Ke_true": Ke_true, "magnet_temperature": T_mag,
         "speed": float(np.mean(w[sel_w])), "window": window}
    if rec.has("current_reference"):
        cr = rec.topic("current_reference")
        d["i_q_ref"] = float(np.mean(cr.y[cr.t >= cr.t[-1] - window]))
    out["lines"].append(f"identification at {d['speed']:.1f} rad/s, i_q* {d.get('i_q_ref', math.nan):.2f} A, "
                        f"magnet {T_mag:.2f} degC: plant L = {L_true * 1e3:.4f} mH, K_e = {Ke_true * 1e3:.4f} mVs")
    for key, label in IDENTIFIERS:
        top = rec.topic(key)
        sel = top.t >= top.t[-1] - window
        L, Ke = float(np.mean(top.x[sel])), float(np.mean(top.y[sel]))
        r = {"L": L, "Ke": Ke, "L_error_pct": 100.0 * (L / L_true - 1.0),
             "Ke_error_pct": 100.0 * (Ke / Ke_true - 1.0),
             "L_std_pct": 100.0 * float(np.std(top.x[sel])) / L_true,
             "Ke_std_pct": 100.0 * float(np.std(top.y[sel])) / Ke_true,
             "L_initial": float(top.x[0]), "Ke_initial": float(top.y[0]),
             "t_L_2pct": _settle_time(top.t, top.x / L_true - 1.0),
             "t_Ke_2pct": _settle_time(top.t, top.y / Ke_true - 1.0)}
        d[key] = r
        out["lines"].append(f"  {label}: L {L * 1e3:.4f} mH ({r['L_error_pct']:+.2f} %, ripple "
                            f"{r['L_std_pct']:.2f} % rms, within 2 % after {r['t_L_2pct']:.3f} s), "
                            f"K_e {Ke * 1e3:.4f} mVs ({r['Ke_error_pct']:+.2f} %, {r['Ke_std_pct']:.2f} %, "
                            f"{r['t_Ke_2pct']:.3f} s)")
    out["metrics"]["pmsm_identification"] = d


def _pmsm_sensorless(scenario, rec, t, w, cfg, out):
    estimators = [(k, lb) for k, lb in ESTIMATORS if k in cfg.get("estimators", dict(ESTIMATORS))]
    if _missing(rec, [k for k, _ in estimators], "sensorless", out):
        return
    p = _plant_machine(scenario).p
    sh = rec.topic("shaft")
    t_end_ramp = float(cfg["t_ramp_end"])
    t_step = float(cfg.get("t_step", math.inf))     # closed loop: a speed step at t_step
    w_max = float(np.max(np.abs(sh.velocity)))
    d = {}
    for key, label in estimators:
        e = rec.topic(key)
        err, w_meas = _angle_error(e, sh, p)
        bad = np.nonzero((np.abs(err) > 0.3) & (e.t < t_step))[0]
        r = {"lock_speed": float(abs(w_meas[bad[-1]])) if len(bad) else 0.0,
             "t_lock": float(e.t[bad[-1]]) if len(bad) else 0.0,
             "initial_error": float(err[0])}
        ramp = (e.t > r["t_lock"] + 0.05) & (e.t < t_end_ramp)
        ss = (e.t > t_end_ramp + 0.1) & (e.t < t_step)
        if np.any(ramp):
            r["ramp_mean_error"] = float(np.mean(err[ramp]))
            r["ramp_max_error"] = float(np.max(np.abs(err[ramp])))
        if np.any(ss):
            r.update(steady_mean_error=float(np.mean(err[ss])),
                     steady_rms_error=float(np.sqrt(np.mean(err[ss] ** 2))),
                     steady_max_error=float(np.max(np.abs(err[ss]))),
                     speed_mean_error=float(np.mean(e.y[ss] - w_meas[ss])),
                     speed_rms_error=float(np.sqrt(np.mean((e.y[ss] - w_meas[ss]) ** 2))))
        edges = np.linspace(0.0, w_max, 6)
        bins = []
        for a, b in zip(edges[:-1], edges[1:]):
            sel = (np.abs(w_meas) >= a) & (np.abs(w_meas) < b) & (e.t > r["t_lock"])
            bins.append([float(a), float(b), float(np.mean(np.abs(err[sel]))) if np.any(sel) else None])
        r["abs_error_by_speed"] = bins
        d[key] = r
        line = (f"{label}: initial error {r['initial_error']:+.2f} rad, locked above {r['lock_speed']:.1f} rad/s "
                f"(t = {r['t_lock']:.3f} s)")
        if "ramp_mean_error" in r:
            line += f", ramp {r['ramp_mean_error'] * 1e3:+.1f} mrad mean (max {r['ramp_max_error'] * 1e3:.1f})"
        if "steady_rms_error" in r:
            line += (f", steady state {r['steady_mean_error'] * 1e3:+.2f} mrad mean, {r['steady_rms_error'] * 1e3:.2f} "
                     f"mrad rms; speed error {r['speed_mean_error']:+.3f} rad/s mean, "
                     f"{r['speed_rms_error']:.3f} rms")
        out["lines"].append(line)
        if math.isfinite(t_step):
            r.update(_closed_loop(rec, e, err, w_meas, t_end_ramp, t_step))
            out["lines"].append(
                f"  loop closed on it: speed error {r['loop_speed_mean_error']:+.3f} rad/s mean before the step; "
                f"step {r['step_from']:g} -> {r['step_to']:g} rad/s ({r['step_current_limited_s'] * 1e3:.1f} ms at "
                f"the current limit): overshoot {r['step_overshoot_pct']:.1f} %, "
                f"max angle error {r['step_max_angle_error'] * 1e3:.1f} mrad, final speed error "
                f"{r['final_speed_error']:+.3f} rad/s, final angle error "
                f"{r['final_rms_angle_error'] * 1e3:.2f} mrad rms")
    out["metrics"]["pmsm_sensorless"] = d


def _closed_loop(rec, e, err, w_meas, t_end_ramp, t_step, window=0.1) -> dict:
    """Speed-loop metrics of a run closed on the estimate ``e`` (seed 001 §9.3.1): measured
    speed [rad/s] against the reference before the step at ``t_step`` [s] and over the last
    ``window`` s; overshoot [%] and the largest angle-estimate error ``err`` [rad] after it;
    how long after it the controller's ``i_q*`` sat at the current limit in force (the
    protection's, recorded in ``protection_limits``) [s]."""
    ref = rec.topic("speed_reference")
    t_limited = math.nan
    if rec.has("current_reference") and rec.has("protection_limits"):
        cr, lim = rec.topic("current_reference"), rec.topic("protection_limits")
        i_lim = np.interp(cr.t, lim.t, lim.x)
        at = (cr.t > t_step) & (np.abs(cr.y) >= 0.999 * i_lim)
        t_limited = float(np.sum(at) * (cr.t[1] - cr.t[0])) if len(cr.t) > 1 else 0.0
    w_ref = np.interp(e.t, ref.t, ref.velocity)
    before = (e.t > t_end_ramp + 0.1) & (e.t < t_step)
    after = e.t > t_step
    last = e.t > e.t[-1] - window
    w0 = float(np.mean(w_ref[before])) if np.any(before) else math.nan
    w1 = float(w_ref[-1])
    over = (float(np.max(w_meas[after])) - w1) / (w1 - w0) * 100.0 if np.any(after) and w1 != w0 else math.nan
    return {"loop_speed_mean_error": float(np.mean(w_meas[before] - w_ref[before])) if np.any(before) else math.nan,
            "step_from": w0, "step_to": w1, "step_overshoot_pct": over, "step_current_limited_s": t_limited,
            "step_max_angle_error": float(np.max(np.abs(err[after]))) if np.any(after) else math.nan,
            "final_speed_error": float(np.mean(w_meas[last] - w_ref[last])),
            "final_rms_angle_error": float(np.sqrt(np.mean(err[last] ** 2)))}


def register(analyses: dict) -> None:
    """Add this module's analyses to ``analyses`` (drive_rig.analysis._ANALYSES)."""
    analyses["pmsm_identification"] = _pmsm_identification
    analyses["pmsm_sensorless"] = _pmsm_sensorless


# -- experiment 5: the grid -----------------------------------------------------------------

def identification_grid(out_dir, speeds=GRID_SPEEDS, loads=GRID_LOADS, **params) -> list[dict]:
    """Run ``pmsm_identification`` composed at every (speed, load) into ``out_dir``; one row each.

    ``params`` go to the scenario (e.g. ``duration``). Rows: ``speed``, ``load``, ``i_q``, and
    the ``L``/``K_e`` errors [%] of both identifiers."""
    from . import scenarios
    from .analysis import analyse
    from .experiment import run_composed

    out_dir = Path(out_dir)
    rows = []
    for load in loads:
        for speed in speeds:
            sc = scenarios.make("pmsm_identification", speed=float(speed), load=float(load), **params)
            bag = out_dir / f"ident_{speed:g}_{load:g}_{params.get('voltage', 'applied')}"
            run_composed(sc, bag)
            m = analyse(sc, bag)["metrics"]["pmsm_identification"]
            row = {"speed": float(speed), "load": float(load), "i_q": m.get("i_q_ref", math.nan),
                   "bag": str(bag), "L_true": m["L_true"], "Ke_true": m["Ke_true"]}
            for key, _ in IDENTIFIERS:
                for q in ("L_error_pct", "Ke_error_pct", "L_std_pct", "Ke_std_pct", "t_L_2pct", "t_Ke_2pct"):
                    row[f"{key}.{q}"] = m[key][q]
            rows.append(row)
    return rows


def grid_table(rows: list[dict]) -> str:
    """Markdown table of the grid (errors of the last window's mean, %)."""
    lines = ["| speed [rad/s] (r/min) | load [N m] (i_q [A]) | STR L [%] | STR K_e [%] | MRAS L [%] | MRAS K_e [%] |"
             " MRAS within 2 % after (L / K_e) [s] |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['speed']:.1f} ({r['speed'] * 30 / math.pi:.0f}) | {r['load']:.2f} ({r['i_q']:.2f}) | "
                     f"{r['ident_str.L_error_pct']:+.2f} | {r['ident_str.Ke_error_pct']:+.2f} | "
                     f"{r['ident_mras.L_error_pct']:+.2f} | {r['ident_mras.Ke_error_pct']:+.2f} | "
                     f"{r['ident_mras.t_L_2pct']:.2f} / {r['ident_mras.t_Ke_2pct']:.2f} |")
    return "\n".join(lines)


def plot_identification_grid(rows: list[dict], out_png, example: dict | None = None) -> Path:
    """The error maps (seed Figs. 9-3, 9-5): L and K_e error [%] against speed, one marker per
    load, STR (left) and MRAS (right); with ``example`` (a row) the time course of its errors."""
    from .bagio import read_bag
    from .plots import _figure

    n = 3 if example else 2
    fig = _figure(n, width=10.0, height_per=2.4)
    axes = fig.subplots(n, 2, squeeze=False)
    loads = sorted({r["load"] for r in rows})
    marks = ("o", "s", "^", "v")
    for col, (key, label) in enumerate(IDENTIFIERS):
        for row_i, (q, name) in enumerate((("L_error_pct", "L"), ("Ke_error_pct", "K_e"))):
            ax = axes[row_i, col]
            for j, load in enumerate(loads):
                sel = sorted((r for r in rows if r["load"] == load), key=lambda r: r["speed"])
                rpm = [r["speed"] * 30 / math.pi for r in sel]
                ax.plot(rpm, [r[f"{key}.{q}"] for r in sel], marker=marks[j % len(marks)], linewidth=0.8,
                        label=f"i_q = {sel[0]['i_q']:.1f} A ({load:g} N m)")
            ax.axhline(0.0, color="k", linewidth=0.5)
            ax.set_title(f"{label}: {name} error (mean of the last window)", fontsize=9)
            ax.set_ylabel(f"{name} error [%]")
            ax.set_xlabel("speed [r/min]")
            ax.legend(fontsize=7)
    if example:
        rec = read_bag(example["bag"])
        for col, (key, label) in enumerate(IDENTIFIERS):
            ax = axes[2, col]
            top = rec.topic(key)
            ax.plot(top.t, 100 * (top.x / example["L_true"] - 1), linewidth=0.7, label="L")
            ax.plot(top.t, 100 * (top.y / example["Ke_true"] - 1), linewidth=0.7, label="K_e")
            ax.axhline(0.0, color="k", linewidth=0.5)
            ax.set_ylim(-35, 35)
            ax.set_title(f"{label}: error over time at {example['speed']:.0f} rad/s, i_q = "
                         f"{example['i_q']:.1f} A", fontsize=9)
            ax.set_ylabel("error [%]")
            ax.set_xlabel("t [s]")
            ax.legend(fontsize=7)
    return _save(fig, out_png)


def plot_sensorless(bag, out_png) -> Path:
    """Angle error against time and speed of both estimators (one sensorless run)."""
    from .bagio import read_bag
    from .plots import _figure

    rec = read_bag(bag)
    desc = rec.description
    p = int(desc["machine"]["parameters"]["p"])
    sh = rec.topic("shaft")
    fig = _figure(3, width=10.0, height_per=2.3)
    ax1, ax2, ax3 = fig.subplots(3, 1)
    ax1.plot(sh.t, sh.velocity, "k", linewidth=0.8, label="encoder")
    for key, label in ESTIMATORS:
        e = rec.topic(key)
        err, w = _angle_error(e, sh, p)
        ax1.plot(e.t, e.y, linewidth=0.6, label=label)
        ax2.plot(e.t, err, linewidth=0.6, label=label)
        ax3.plot(w, err, ".", markersize=0.8, label=label)
    ax1.set_ylabel("speed [rad/s]")
    ax1.set_ylim(-20, 1.3 * max(1.0, float(np.max(sh.velocity))))
    ax1.legend(fontsize=7)
    ax1.set_title(f"{desc.get('title', '')}", fontsize=9)
    ax2.set_ylabel("angle error [rad el.]")
    ax2.set_xlabel("t [s]")
    ax3.set_ylabel("angle error [rad el.]")
    ax3.set_xlabel("measured speed [rad/s]")
    ax3.set_ylim(-0.3, 0.3)
    for ax in (ax2, ax3):
        ax.axhline(0.0, color="k", linewidth=0.5)
    return _save(fig, out_png)


def plot_sensorless_step(runs, out_png, before: float = 0.02, after: float = 0.1) -> Path:
    """The speed step of ``pmsm_sensorless_speed_step`` runs side by side (``runs``: a list of
    ``(label, bag)``): measured and reference speed, the angle error of the estimate the loop
    is closed on (``wrap(theta_c - p theta_m)``) and ``i_q*`` with the current limit, from
    ``before`` s ahead of the step to ``after`` s past it."""
    from .bagio import read_bag
    from .plots import _figure

    fig = _figure(3, width=10.0, height_per=2.3)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    for j, (label, bag) in enumerate(runs):
        rec = read_bag(bag)
        desc = rec.description
        p = int(desc["machine"]["parameters"]["p"])
        prm = desc["parameters"]
        t_step = float(prm["t_step"])
        key = f"sensorless_{prm['estimator']}"
        sh, e, cr = rec.topic("shaft"), rec.topic(key), rec.topic("current_reference")
        err, _ = _angle_error(e, sh, p)
        s_sh = (sh.t > t_step - before) & (sh.t < t_step + after)
        s_e = (e.t > t_step - before) & (e.t < t_step + after)
        s_c = (cr.t > t_step - before) & (cr.t < t_step + after)
        line, = ax1.plot(sh.t[s_sh] - t_step, sh.velocity[s_sh], linewidth=0.9, label=f"{label}: encoder")
        ax1.plot(e.t[s_e] - t_step, e.y[s_e], "--", color=line.get_color(), linewidth=0.7,
                 label=f"{label}: estimate")
        ax2.plot(e.t[s_e] - t_step, err[s_e], color=line.get_color(), linewidth=0.8, label=label)
        ax3.plot(cr.t[s_c] - t_step, cr.y[s_c], color=line.get_color(), linewidth=0.8, label=label)
        if j == 0:
            ref = rec.topic("speed_reference")
            s_r = (ref.t > t_step - before) & (ref.t < t_step + after)
            ax1.plot(ref.t[s_r] - t_step, ref.velocity[s_r], "k:", linewidth=0.8, label="reference")
            if rec.has("protection_limits"):
                lim = rec.topic("protection_limits")
                s_l = (lim.t > t_step - before) & (lim.t < t_step + after)
                ax3.plot(lim.t[s_l] - t_step, lim.x[s_l], "k:", linewidth=0.8, label="current limit")
    ax1.set_ylabel("speed [rad/s]")
    ax1.legend(fontsize=6, ncol=2)
    ax1.set_title("speed step with the FOC closed on the sensorless estimate (seed 001 §9.3.1)", fontsize=9)
    ax2.set_ylabel("angle error [rad el.]")
    ax2.set_ylim(-1.6, 1.6)
    ax2.axhline(0.0, color="k", linewidth=0.5)
    ax2.legend(fontsize=6)
    ax3.set_ylabel("i_q* [A]")
    ax3.set_xlabel("time after the step [s]")
    ax3.legend(fontsize=6)
    return _save(fig, out_png)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m drive_rig.brushless_analysis", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("grid", help="experiment 5: identifiers over a grid of speed and load (composed)")
    g.add_argument("out_dir")
    g.add_argument("--png", default=None)
    g.add_argument("--duration", type=float, default=1.0)
    g.add_argument("--dead-time", type=float, default=0.0, help="inverter dead time [s]")
    g.add_argument("--voltage", default="applied", choices=("applied", "commanded"),
                   help="the identifiers' voltage: the plant's applied or the controller's command")
    s = sub.add_parser("sensorless", help="figure of a pmsm_sensorless_estimation recording")
    s.add_argument("bag")
    s.add_argument("png")
    st = sub.add_parser("sensorless-step", help="the speed steps of pmsm_sensorless_speed_step recordings")
    st.add_argument("png")
    st.add_argument("runs", nargs="+", metavar="LABEL=BAG")
    a = ap.parse_args(argv)
    if a.cmd == "sensorless-step":
        runs = [r.split("=", 1) for r in a.runs]
        bad = [r[0] for r in runs if len(r) != 2]
        if bad:
            ap.error(f"sensorless-step: runs are LABEL=BAG, got {', '.join(bad)}")
        print(plot_sensorless_step(runs, a.png))
        return 0
    if a.cmd == "grid":
        rows = identification_grid(a.out_dir, duration=a.duration, dead_time=a.dead_time, voltage=a.voltage)
        print(grid_table(rows))
        if a.png:
            slow = min(rows, key=lambda r: r["speed"] * r["load"])     # the hardest point
            print(plot_identification_grid(rows, a.png, example=slow))
    else:
        print(plot_sensorless(a.bag, a.png))
    return 0


if __name__ == "__main__":
    sys.exit(main())
