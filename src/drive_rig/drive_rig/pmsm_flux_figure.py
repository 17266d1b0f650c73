"""Figure of the PMSM flux-estimation experiment (seed 003 Fig. 3) from its recording.

``python -m drive_rig.pmsm_flux_figure BAG OUT.png``: the estimated Psi_q0, Psi_q6, Psi_q12
(and Psi_d6, Psi_d12) over time against the plant's true values (``drive_rig.analysis``,
``pmsm_flux``), and the estimated torque (13).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .bagio import read_bag
from .plots import _decimate, _figure


def plot_flux_estimation(bag, out_png, scenario=None) -> Path:
    from . import scenarios
    from .analysis import analyse

    rec = read_bag(bag)
    if scenario is None:
        desc = rec.description or {}
        scenario = scenarios.make(desc.get("scenario", "pmsm_flux_estimation"), **(desc.get("parameters") or {}))
    m = analyse(scenario, Path(bag))["metrics"]["pmsm_flux"]["coefficients"]
    q, d = rec.topic("flux_coefficients_q"), rec.topic("flux_coefficients_d")
    panels = [("Psi_q0", q.t, q.x), ("Psi_q6", q.t, q.y), ("Psi_q12", q.t, q.z)]
    fig = _figure(4, width=9.0, height_per=1.9)
    axes = fig.subplots(4, 1, sharex=True)
    for ax, (name, t, y) in zip(axes, panels):
        tt, yy = _decimate(t, y * 1e3, 4000)
        ax.plot(tt, yy, linewidth=0.7, label=f"estimate (final {m[name]['estimate'] * 1e3:.4g} mVs, "
                                               f"error {m[name]['error_pct']:+.2f} %)")
        ax.axhline(m[name]["true"] * 1e3, color="tab:red", linestyle="--", linewidth=1.0,
                   label=f"plant {m[name]['true'] * 1e3:.4g} mVs")
        ax.set_ylabel(f"$\\Psi_{{{name[4:]}}}$ [mVs]")
        ax.legend(loc="lower right", fontsize=8)
        ax.grid(True, alpha=0.3)
    ax = axes[3]
    for name, y in (("Psi_d6", d.x), ("Psi_d12", d.y)):
        tt, yy = _decimate(d.t, y * 1e3, 4000)
        ax.plot(tt, yy, linewidth=0.7, label=f"{name} estimate (plant 0)")
    ax.set_ylabel("d-axis [mVs]")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(scenario.title, fontsize=11)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


if __name__ == "__main__":
    plot_flux_estimation(sys.argv[1], sys.argv[2])
