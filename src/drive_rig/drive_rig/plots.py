"""PNG figures of recordings and step responses (matplotlib, Agg canvas, no pyplot).

Pure module (no rclpy). Figures are drawn on a :class:`matplotlib.figure.Figure` with an
Agg canvas, so nothing depends on (or changes) the process's matplotlib backend.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from drive_core.errors import BagError

__all__ = ["plot_recording", "plot_step_comparison", "RAD_S_TO_RPM"]

#: 1 rad/s in r/min.
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
_MAX_POINTS = 20000


def _figure(n_panels: int, width: float = 11.0, height_per: float = 2.3):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, max(3.0, height_per * n_panels + 0.8)), dpi=110,
                 layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _decimate(t: np.ndarray, y: np.ndarray, max_points: int = _MAX_POINTS):
    """Min/max envelope per bucket, so a long record keeps its peaks at a plottable size."""
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(np.int64)
    tt = np.empty(2 * buckets)
    yy = np.empty(2 * buckets)
    for k in range(buckets):
        a, b = edges[k], edges[k + 1]
        seg = y[a:b]
        if not len(seg) or np.isnan(seg).all():
            tt[2 * k:2 * k + 2] = t[a:b][:1].repeat(2) if b > a else np.nan
            yy[2 * k:2 * k + 2] = np.nan
            continue
        i, j = int(np.nanargmin(seg)), int(np.nanargmax(seg))
        lo, hi = sorted((i, j))
        tt[2 * k], tt[2 * k + 1] = t[a + lo], t[a + hi]
        yy[2 * k], yy[2 * k + 1] = seg[lo], seg[hi]
    return tt, yy


def _signal(rec, key: str, field: str):
    """(t, values) of a topic field if present with some finite value, else None."""
    try:
        if not rec.has(key):
            return None
        data = rec.topic(key)
    except (BagError, KeyError):
        return None
    if field not in data.fields:
        return None
    y = np.asarray(data.fields[field], dtype=np.float64)
    if not len(y) or not np.isfinite(y).any():
        return None
    return data.t, y


def _line(ax, sig, label: str, **kw) -> None:
    t, y = _decimate(*sig)
    ax.plot(t, y, label=label, linewidth=kw.pop("linewidth", 1.0), **kw)


def _title_of(rec) -> str:
    desc = getattr(rec, "description", {}) or {}
    parts = [Path(rec.path).name]
    m = desc.get("machine") if isinstance(desc, dict) else None
    if isinstance(m, dict):
        parts.append(f"{m.get('machine', '')} {m.get('name', '')}".strip())
    s = desc.get("scenario") if isinstance(desc, dict) else None
    if isinstance(s, dict):
        name = s.get("name") or s.get("type") or s.get("kind")
        if name:
            parts.append(f"scenario {name}")
    elif isinstance(s, str):
        parts.append(f"scenario {s}")
    return " | ".join(p for p in parts if p)


def plot_recording(rec, out_png: str | os.PathLike, title: str | None = None) -> Path:
    """Multi-panel PNG of a DC-rig recording (bag or CSV :class:`~drive_rig.bagio.Recording`).

    Panels (each drawn only if at least one of its signals is in the recording):

    1. speed: measured (``shaft.velocity``) vs reference (``speed_reference.velocity``),
       rad/s left axis, r/min right axis;
    2. armature current: measured (``phase_currents.x``), current reference
       (``current_reference.x``) and the protection current limit +-``protection_limits.x``;
    3. armature voltage: applied (``phase_voltages.x``) vs commanded (``voltage_command.x``);
    4. torque: load torque command (``load_torque_command.torque_z``), estimated load torque
       (``load_torque_estimate.torque_z``) and the shaft torque sensor (``shaft.effort``);
    5. protection: energy meter / threshold (``protection_limits.z``) and torque enable
       (``protection_limits.y``).

    Returns
    -------
    Path
        ``out_png``.

    Raises
    ------
    BagError
        The recording has none of these signals.
    """
    S = lambda key, field: _signal(rec, key, field)  # noqa: E731
    desc = getattr(rec, "description", None) or {}
    ac = (desc.get("machine") or {}).get("machine", "dc") != "dc"
    panels = []
    speed = [(S("shaft", "velocity"), "measured", {}),
             (S("speed_reference", "velocity"), "reference", {"linestyle": "--"})]
    sensorless = ((desc.get("nodes") or {}).get("controller") or {}).get("executable") == "irfoc_controller"
    if sensorless:  # the sensorless controller's speed estimate travels in current_reference.z
        speed.append((S("current_reference", "z"), "estimated (controller)", {"linestyle": ":"}))
    panels.append(("speed", speed))
    limit = S("protection_limits", "x")
    if ac:
        current = [(S("phase_currents", "x"), "measured $i_a$", {"linewidth": 0.6}),
                   (S("current_reference", "x"), "reference $i_d^*$", {"linestyle": "--"}),
                   (S("current_reference", "y"), "reference $i_q^*$", {"linestyle": "--"})]
    else:
        current = [(S("phase_currents", "x"), "measured $i_a$", {}),
                   (S("current_reference", "x"), "reference $i_a^*$", {"linestyle": "--"})]
    panels.append(("current", current + ([(limit, "protection limit", {"color": "tab:red",
                                                                         "linestyle": ":"})]
                                         if limit else [])))
    panels.append(("voltage", [(S("phase_voltages", "x"), "applied $v_a$", {}),
                               (S("voltage_command", "x"), "commanded $v_a^*$",
                                {"linestyle": "--"})]))
    panels.append(("torque", [(S("load_torque_command", "torque_z"), "load torque command", {}),
                              (S("load_torque_estimate", "torque_z"), "estimated load torque",
                               {"linestyle": "--"}),
                              (S("shaft", "effort"), "shaft torque (sensor)", {"alpha": 0.7})]))
    panels.append(("protection", [(S("protection_limits", "z"), "energy meter / threshold", {}),
                                  (S("protection_limits", "y"), "torque enable", {})]))
    panels = [(kind, [s for s in sigs if s[0] is not None]) for kind, sigs in panels]
    panels = [(kind, sigs) for kind, sigs in panels if sigs]
    if not panels:
        raise BagError(f"{getattr(rec, 'source', 'recording')} {rec.path} has none of the plotted "
                       f"signals (speed, current, voltage, torque, protection); it has: "
                       f"{', '.join(getattr(rec, 'topics', {})) or 'nothing'}")

    fig = _figure(len(panels))
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    ylabels = {"speed": "speed [rad/s]",
               "current": "phase current / dq reference [A]" if ac else "armature current [A]",
               "voltage": "phase voltage [V]" if ac else "armature voltage [V]",
               "torque": "torque [N m]",
               "protection": "meter [-]"}
    for ax, (kind, sigs) in zip(axes, panels):
        if kind == "protection":
            meter = [s for s in sigs if s[1].startswith("energy")]
            enable = [s for s in sigs if s[1] == "torque enable"]
            handles = []
            if meter:
                _line(ax, meter[0][0], meter[0][1], color="tab:purple")
                ax.axhline(1.0, color="tab:red", linestyle=":", linewidth=0.8, label="trip level")
            if enable:
                ax2 = ax.twinx()
                t, y = _decimate(*enable[0][0])
                ax2.step(t, y, where="post", color="tab:green", linewidth=1.0, label="torque enable")
                ax2.set_ylabel("enable [1/0]")
                # enable = 1 sits at 2/3 of the panel, well apart from the meter's trip line
                ax2.set_ylim(-0.25, 1.5)
                ax2.set_yticks([0, 1])
                handles = ax2.get_legend_handles_labels()
            h, lab = ax.get_legend_handles_labels()
            if handles:
                h, lab = h + handles[0], lab + handles[1]
            ax.legend(h, lab, loc="best", fontsize=8)
            ax.set_ylabel(ylabels[kind] if meter else "")
        else:
            for sig, label, kw in sigs:
                if label == "protection limit":
                    t, y = _decimate(*sig)
                    ax.plot(t, y, label=label, linewidth=0.9, **kw)
                    ax.plot(t, -y, linewidth=0.9, **kw)
                else:
                    _line(ax, sig, label, **kw)
            ax.set_ylabel(ylabels[kind])
            if kind == "torque":
                # a few mN m of observer transient must not fill the panel: span at least
                # a quarter of the rated torque (or 0.5 N m without a rating)
                rated = ((getattr(rec, "description", None) or {}).get("machine", {})
                         .get("rated", {}) or {}).get("T") or 2.0
                lo, hi = ax.get_ylim()
                need = 0.25 * float(rated)
                if hi - lo < need:
                    mid = 0.5 * (hi + lo)
                    ax.set_ylim(min(lo, mid - need / 2, 0.0 - 0.05 * need), max(hi, mid + need / 2))
            ax.legend(loc="best", fontsize=8)
        if kind == "speed":
            sec = ax.secondary_yaxis("right", functions=(lambda w: w * RAD_S_TO_RPM,
                                                         lambda n: n / RAD_S_TO_RPM))
            sec.set_ylabel("speed [r/min]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title if title is not None else _title_of(rec), fontsize=11)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def _metrics_text(m, unit: str) -> str:
    def ms(x):
        return "n/a" if x is None or not math.isfinite(x) else f"{x * 1e3:.4g} ms"

    return (f"rise 10-90 %: {ms(m.rise_time)}\n"
            f"settling {m.settling_band * 100:g} %: {ms(m.settling_time)}\n"
            f"overshoot: {m.overshoot_percent:.3g} %\n"
            f"final: {m.final_value:.5g} {unit}")


def plot_step_comparison(t, y, t_pred, y_pred, out_png: str | os.PathLike, *,
                         reference: float | None = None, measured_metrics=None,
                         predicted_metrics=None, title: str | None = None,
                         ylabel: str = "speed [rad/s]", unit: str = "rad/s",
                         labels: Sequence[str] = ("recorded", "transfer function"),
                         settling_band: float | None = None) -> Path:
    """Recorded step response vs a transfer-function prediction, with their metrics.

    Parameters
    ----------
    t, y : array_like
        Recorded response, time from the step [s].
    t_pred, y_pred : array_like
        Prediction on its own time grid (e.g. :func:`drive_rig.metrics.transfer_function_step`).
    reference : float, optional
        Commanded final value (drawn as a line; with ``settling_band`` also its band).
    measured_metrics, predicted_metrics : drive_rig.metrics.StepMetrics, optional
        Printed in the legend boxes.
    labels : (str, str)
        Legend names of the recorded and predicted curves.

    Returns
    -------
    Path
        ``out_png``. A second panel shows ``recorded - predicted`` (prediction interpolated
        at the recorded times) over their common time span.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    tp = np.asarray(t_pred, dtype=np.float64)
    yp = np.asarray(y_pred, dtype=np.float64)
    if t.shape != y.shape or tp.shape != yp.shape:
        raise ValueError("plot_step_comparison: t/y and t_pred/y_pred must have equal lengths")
    fig = _figure(2, height_per=2.8)
    ax, ax_res = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1.3])
    _line(ax, (t, y), labels[0], color="tab:blue")
    ax.plot(tp, yp, label=labels[1], color="tab:orange", linestyle="--", linewidth=1.3)
    if reference is not None:
        ax.axhline(reference, color="0.4", linewidth=0.8, label="reference")
        if settling_band:
            for s in (1 - settling_band, 1 + settling_band):
                ax.axhline(reference * s, color="0.6", linewidth=0.6, linestyle=":")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="center right", fontsize=8)
    boxes = [(measured_metrics, labels[0], 0.50, "tab:blue"),
             (predicted_metrics, labels[1], 0.75, "tab:orange")]
    for m, label, x, color in boxes:
        if m is not None:
            ax.text(x, 0.04, f"{label}\n" + _metrics_text(m, unit), transform=ax.transAxes,
                    fontsize=8, va="bottom", ha="left", color=color,
                    bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85,
                          "edgecolor": color})
    lo, hi = max(t.min(), tp.min()), min(t.max(), tp.max())
    mask = (t >= lo) & (t <= hi)
    if mask.any():
        res = y[mask] - np.interp(t[mask], tp, yp)
        _line(ax_res, (t[mask], res), f"{labels[0]} - {labels[1]}", color="tab:gray")
        ax_res.axhline(0.0, color="0.3", linewidth=0.6)
        ax_res.legend(loc="best", fontsize=8)
    ax_res.set_ylabel(f"difference [{unit}]")
    ax_res.set_xlabel("time from step [s]")
    ax_res.grid(True, alpha=0.3)
    fig.suptitle(title or "step response: recorded vs predicted", fontsize=11)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
