"""Figures of the induction-motor experiments of seed 000 (Figs. 11-13), from their recordings.

``python -m drive_rig.im_figures load_step BAG OUT.png``: speed (measured, estimated, target)
and its error, the dynamo torque against the load-torque estimate, and the measured against
the simulated ``i_q`` (the paper's Figs. 12 and 13).

``python -m drive_rig.im_figures steady_state OUT.png BAG [BAG ...]``: the speed error of the
runs with and without the thermal model, the plant's and the estimator's temperatures and the
simulated motor's Rr (the paper's Fig. 10).

``python -m drive_rig.im_figures acceleration OUT.png BAG [BAG ...]``: the measured speed of
each variant against the ramped reference, the tracking error from the encoder angle
(``im_analysis.smooth_speed``) and the simulated motor's speed error (the paper's Fig. 11).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .bagio import read_bag
from .im_analysis import (RPM, acceleration_findings, load_step_findings, smooth_speed,
                          steady_state_findings, window_speed)
from .plots import _decimate, _figure


def _desc(rec):
    return rec.description or {}


def plot_load_step(bag, out_png) -> Path:
    rec = read_bag(bag)
    a = _desc(rec).get("analysis", {}).get("im_load_step", {})
    d = load_step_findings(rec, a["t_on"], a["t_off"], a["speed"], a["load"], a.get("t_rise", 0.0))
    shaft, cr = rec.topic("shaft"), rec.topic("current_reference")
    fig = _figure(4, width=9.0, height_per=2.0)
    ax = fig.subplots(4, 1, sharex=True)
    for t, y, lab, kw in ((shaft.t, shaft.velocity / RPM, "measured (verification)", {}),
                          (cr.t, cr.z / RPM, "estimated (simulated motor)", {"linestyle": ":"})):
        tt, yy = _decimate(t, y, 4000)
        ax[0].plot(tt, yy, linewidth=0.8, label=lab, **kw)
    ax[0].axhline(a["speed"] / RPM, color="k", linewidth=0.6, linestyle="--", label="target")
    ax[0].set_ylabel("speed [r/min]")
    tt, yy = _decimate(shaft.t, shaft.velocity / RPM - a["speed"] / RPM, 4000)
    ax[1].plot(tt, yy, linewidth=0.8)
    ax[1].set_ylabel("error [r/min]")
    ax[1].set_title(f"max error {d['max_error_on_rpm']:.1f} r/min applied, "
                    f"{d['max_error_release_rpm']:.1f} r/min at the release (seed 000: 16 r/min)", fontsize=9)
    cmd, est = rec.topic("load_torque_command"), rec.topic("load_torque_estimate")
    for t, y, lab in ((cmd.t, cmd.torque_z, "dynamo torque command"), (est.t, est.torque_z, "estimated $T_L$")):
        tt, yy = _decimate(t, y, 4000)
        ax[2].plot(tt, yy, linewidth=0.8, label=lab)
    ax[2].set_ylabel("torque [N m]")
    rc = rec.topic("rfoc_currents")
    for y, lab in ((rc.x, "measured $i_q$"), (rc.y, "estimated (simulated) $i_q$")):
        tt, yy = _decimate(rc.t, y, 4000)
        ax[3].plot(tt, yy, linewidth=0.8, label=lab)
    ax[3].set_ylabel("$i_q$ [A]")
    ax[3].set_xlabel("time [s]")
    for x in ax:
        x.grid(True, alpha=0.3)
        if x.get_legend_handles_labels()[0]:
            x.legend(loc="best", fontsize=8)
    fig.suptitle(_desc(rec).get("title", "IM load test"), fontsize=10)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def plot_acceleration(out_png, bags) -> Path:
    """Speed, tracking error and the simulated motor's speed error of ``im_acceleration`` runs
    (one line per bag; the legend names the variant, the title the adaptation and breakaway)."""
    fig = _figure(3, width=9.0, height_per=2.4)
    ax = fig.subplots(3, 1, sharex=True)
    ref_done = False
    conditions = set()
    for bag in bags:
        rec = read_bag(bag)
        desc = _desc(rec)
        a = desc.get("analysis", {}).get("im_acceleration", {})
        d = acceleration_findings(rec, a["t0"], a["t1"], a["speed"])
        params = desc.get("parameters") or {}
        variant = params.get("variant", "?")
        br = params.get("breakaway", 0.0)
        conditions.add(f"{params.get('adaptation', 'lead')} adaptation, breakaway "
                       + (f"{br:g} N m" if br else "of the machine file"))
        shaft, ref = rec.topic("shaft"), rec.topic("speed_reference")
        if not ref_done:
            ax[0].plot(ref.t, ref.velocity / RPM, "k--", linewidth=0.7, label="reference")
            ref_done = True
        tt, yy = _decimate(shaft.t, shaft.velocity / RPM, 4000)
        ax[0].plot(tt, yy, linewidth=0.8, label=variant)
        w = smooth_speed(shaft.t, shaft.position, shaft.velocity)      # centred: no sensor lag
        e = w / RPM - np.interp(shaft.t, ref.t, ref.velocity) / RPM
        fit = shaft.t <= shaft.t[-1] - 0.01           # the last half window has no centred fit
        tt, yy = _decimate(shaft.t[fit], e[fit], 4000)
        ax[1].plot(tt, yy, linewidth=0.8,
                   label=f"{variant}: rms {d['rms_error_ramp_rpm']:.2f} on the ramp, peak "
                         f"{d['max_error_start_rpm']:.1f} at the start, osc. "
                         f"{d['oscillation_start_rpm']:.2f}/{d['oscillation_end_rpm']:.2f} r/min")
        cr = rec.topic("current_reference")
        m = cr.t <= shaft.t[fit][-1]
        tt, yy = _decimate(cr.t[m], (cr.z[m] - np.interp(cr.t[m], shaft.t, w)) / RPM, 4000)
        ax[2].plot(tt, yy, linewidth=0.8,
                   label=f"{variant}: max {d.get('est_error_max_rpm', float('nan')):.1f} r/min")
    ax[0].set_ylabel("speed [r/min]")
    ax[1].set_ylabel("error [r/min]\n(encoder angle, 20 ms fit)")
    ax[2].set_ylabel("simulated motor\n- measured [r/min]")
    ax[2].set_xlabel("time [s]")
    for x in ax:
        x.grid(True, alpha=0.3)
        x.legend(loc="best", fontsize=8)
    fig.suptitle("IM acceleration test (seed 000 Fig. 11): 0 -> 1000 r/min in 1.3 s; "
                 + "; ".join(sorted(conditions)), fontsize=10)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def plot_steady_state(out_png, bags) -> Path:
    """Speed error and temperatures of ``im_steady_state`` runs (with / without thermal model)."""
    fig = _figure(3, width=9.0, height_per=2.3)
    ax = fig.subplots(3, 1, sharex=True)
    for bag in bags:
        rec = read_bag(bag)
        desc = _desc(rec)
        a = desc.get("analysis", {}).get("im_steady_state", {})
        k = a.get("time_scale", 1.0)
        d = steady_state_findings(rec, a["speed"], a["t_settled"], k)
        with_th = (desc.get("parameters") or {}).get("thermal_model", True)
        lab = "with thermal model" if with_th else "without thermal model"
        shaft = rec.topic("shaft")
        tm, wm = window_speed(shaft.t, shaft.position, d["window_s"])
        m = tm > a["t_settled"]
        ax[0].plot(tm[m] * k, (wm[m] - a["speed"]) / RPM, linewidth=0.9,
                   label=f"{lab}: drift {d['drift_rpm']:+.2f} r/min, end {d['error_end_rpm']:+.2f} r/min")
        est = rec.topic("im_parameter_estimate")
        if with_th:
            for key, name, col in (("temperature_stator", "stator", "tab:red"),
                                   ("temperature_rotor", "rotor", "tab:purple")):
                T = rec.topic(key)
                tt, yy = _decimate(T.t * k, T.temperature, 2000)
                ax[1].plot(tt, yy, color=col, linewidth=0.9, label=f"plant {name}")
            for y, name, col in ((est.x, "stator", "tab:red"), (est.y, "rotor", "tab:purple")):
                tt, yy = _decimate(est.t * k, y, 2000)
                ax[1].plot(tt, yy, color=col, linestyle=":", linewidth=1.2, label=f"estimated {name}")
        m = est.t > a["t_settled"]             # after the start (deep bar at the start's slip)
        tt, yy = _decimate(est.t[m] * k, est.z[m], 2000)
        ax[2].plot(tt, yy, linewidth=0.9, label=f"Rr of the simulated motor, {lab}")
    ax[0].set_ylabel("speed error [r/min]")
    ax[1].set_ylabel("temperature [degC]")
    ax[2].set_ylabel("$R_r$ [ohm]")
    ax[2].set_xlabel("time [s] (thermal time: simulated time x the run's time scale)")
    for x in ax:
        x.grid(True, alpha=0.3)
        x.legend(loc="best", fontsize=8)
    fig.suptitle("IM steady state (seed 000 Fig. 10): 1000 r/min, half rated load", fontsize=10)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) >= 3 and argv[0] == "load_step":
        plot_load_step(argv[1], argv[2])
        return 0
    if len(argv) >= 3 and argv[0] == "steady_state":
        plot_steady_state(argv[1], argv[2:])
        return 0
    if len(argv) >= 3 and argv[0] == "acceleration":
        plot_acceleration(argv[1], argv[2:])
        return 0
    print(__doc__)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
