"""Figures of seed 003's pulsating-torque experiments (issue 4, experiments 2-4), from two recordings.

``python -m drive_rig.pmsm_compensation_figures KIND BAG_WITHOUT BAG_WITH OUT.png`` with
``KIND`` one of

* ``ripple`` (Fig. 4): estimated torque and speed of the speed step with the classical (a) and
  the feedback-linearising (b) torque controller, with a zoom into the steady state;
* ``cogging`` (Fig. 2): speed, speed error and torque reference through the speed staircase
  without and with the adaptive compensation, and the oscillation at each speed;
* ``spectra`` (Fig. 5): amplitude spectra of the estimated torque and of the speed in steady
  state, ``*`` without and ``o`` with compensation;
* ``heating`` (seed 001 Fig. 9-6): torque error, magnet temperature and torque constant over a
  heating run with the nominal and with the identified torque constant.

Numbers from :mod:`drive_rig.pmsm_analysis`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .bagio import read_bag
from .plots import _decimate, _figure
from .pmsm_analysis import analyse_bag, compare_cogging, compare_ripple, compare_spectra

__all__ = ["plot_ripple", "plot_cogging", "plot_spectra", "plot_heating"]


def _save(fig, out_png) -> Path:
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def plot_ripple(bag_without, bag_with, out_png) -> Path:
    """Fig. 4: classical (left) vs feedback-linearising (right) torque control."""
    cmp = compare_ripple(bag_without, bag_with)
    fig = _figure(3, width=11.0, height_per=2.2)
    axes = fig.subplots(3, 2, sharey="row")
    for col, (bag, label, key) in enumerate(((bag_without, "a) classical torque control", "without"),
                                             (bag_with, "b) feedback-linearising (17)-(18)", "with"))):
        rec = read_bag(bag)
        sh, te = rec.topic("shaft"), rec.topic("torque_estimate")
        m = cmp[key]
        ax = axes[0, col]
        ax.plot(*_decimate(te.t, te.torque_z, 6000), linewidth=0.6)
        ax.set_title(f"{label}: estimated-torque ripple {m['estimated torque (13)']['std']:.4f} N m rms", fontsize=9)
        ax.set_ylabel("estimated torque [N m]")
        ax = axes[1, col]
        ax.plot(*_decimate(sh.t, sh.velocity, 6000), linewidth=0.6)
        ax.set_title(f"speed ripple {m['speed']['std']:.4f} rad/s rms, {m['speed']['pp']:.3f} peak to peak",
                     fontsize=9)
        ax.set_ylabel("speed [rad/s]")
        ax = axes[2, col]
        t_end = sh.t[-1]
        sel = sh.t >= t_end - 0.3
        ax.plot(sh.t[sel], sh.effort[sel], linewidth=0.7, label="air-gap torque (rig's torque sensor)")
        selt = te.t >= t_end - 0.3
        ax.plot(te.t[selt], te.torque_z[selt], linewidth=0.7, linestyle="--", label="estimated torque (13)")
        ax.set_title(f"steady state: air-gap torque ripple {m['air-gap torque (torque sensor)']['std']:.4f} N m rms",
                     fontsize=9)
        ax.set_ylabel("torque [N m]")
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=7, loc="lower right")
        for a in axes[:, col]:
            a.grid(True, alpha=0.3)
    fig.suptitle("PMSM ripple compensation (seed 003 Fig. 4): speed step, 20 % load, flux harmonics "
                 "Psi_q6 = 4 mVs, Psi_q12 = 2 mVs", fontsize=10)
    return _save(fig, out_png)


def plot_cogging(bag_without, bag_with, out_png) -> Path:
    """Fig. 2: speed tracking without and with the adaptive cogging compensation."""
    cmp = compare_cogging(bag_without, bag_with)
    fig = _figure(4, width=10.0, height_per=2.0)
    axes = fig.subplots(4, 1)
    for bag, label, style in ((bag_without, "without compensation", "-"), (bag_with, "with compensation", "-")):
        rec = read_bag(bag)
        sh, ref, cr = rec.topic("shaft"), rec.topic("speed_reference"), rec.topic("current_reference")
        w_ref = np.interp(sh.t, ref.t, ref.velocity)
        axes[0].plot(*_decimate(sh.t, sh.velocity, 8000), linewidth=0.5, linestyle=style, label=label)
        axes[1].plot(*_decimate(sh.t, sh.velocity - w_ref, 8000), linewidth=0.5, label=label)
        axes[2].plot(*_decimate(cr.t, cr.z, 8000), linewidth=0.5, label=label)
    axes[0].set_ylabel("speed [rad/s]")
    axes[1].set_ylabel("speed error [rad/s]")
    axes[2].set_ylabel("torque reference [N m]")
    axes[2].set_xlabel("time [s]")
    rows = cmp["plateaus"]
    v = [r["speed"] for r in rows]
    ax = axes[3]
    for key, mk in (("without", "*"), ("with", "o")):
        ax.semilogy(v, [r[key]["std"] for r in rows], marker=mk, label=f"{key}: rms oscillation")
        ax.semilogy(v, [r[key]["A24"] for r in rows], marker=mk, linestyle="--", label=f"{key}: 24/rev amplitude")
    ax.set_xscale("log")
    ax.minorticks_off()
    ax.set_xticks(v)
    ax.set_xticklabels([f"{x:g}" for x in v])
    ax.set_xlabel("speed [rad/s]")
    ax.set_ylabel("speed oscillation [rad/s]")
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle("PMSM cogging compensation (seed 003 Fig. 2): speed staircase at 20 % load, adaptive "
                 "feed-forward (20)-(23), weighting exp(-|w|/w_w)", fontsize=10)
    return _save(fig, out_png)


def plot_spectra(bag_without, bag_with, out_png, f_max: float = 100.0) -> Path:
    """Fig. 5: discrete spectra of the estimated torque and the speed, * without, o with."""
    cmp = compare_spectra(bag_without, bag_with)
    fig = _figure(2, width=10.0, height_per=2.6)
    axes = fig.subplots(1, 2)
    for ax, name, unit in zip(axes, ("estimated torque", "speed"), ("N m", "rad/s")):
        d = cmp[name]
        sel = (d["f"] > 0.3) & (d["f"] <= f_max)
        f = d["f"][sel]
        ax.semilogy(f, d["without"][sel], linestyle="none", marker="*", markersize=3, label="* without compensation")
        ax.semilogy(f, d["with"][sel], linestyle="none", marker="o", markersize=2.5, markerfacecolor="none",
                    label="o with compensation")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"{name} amplitude [{unit}]")
        ax.set_title(f"{name}: largest line {d['peak_without']:.2e} -> {d['peak_with']:.2e} {unit}; "
                     f"max gain {d['max_gain']:.2f}", fontsize=9)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle("PMSM spectra in steady state (seed 003 Fig. 5)", fontsize=10)
    return _save(fig, out_png)


def plot_heating(bag_without, bag_with, out_png) -> Path:
    """Seed 001 Fig. 9-6 b/c: torque error over the operating time, nominal vs identified K_t."""
    fig = _figure(3, width=9.0, height_per=2.0)
    axes = fig.subplots(3, 1, sharex=True)
    for bag, label in ((bag_without, "nominal K_t (Fig. 9-6b)"), (bag_with, "identified K_t (Fig. 9-6c)")):
        m = analyse_bag(bag)[2]["metrics"]["pmsm_kt_heating"]
        rows = m["rows"]
        tm = np.array([r["operating_time"] for r in rows]) / 60.0
        axes[0].plot(tm, [r["error_pct"] for r in rows], marker=".",
                     label=f"{label}: end {m['last']['error_pct']:+.2f} %")
        axes[1].plot(tm, [r["T_magnet"] for r in rows], label=label)
        axes[2].plot(tm, [r["K_t_hat"] for r in rows], label=f"run with {label.split(' (')[0]}: estimate 3/2 p Psi^_q0")
    axes[2].plot(tm, [r["K_t_true"] for r in rows], color="k", linestyle=":",
                 label="plant 3/2 p s psi_pm (identified run)")
    axes[0].set_ylabel("torque error [%]")
    axes[1].set_ylabel("magnet temperature [degC]")
    axes[2].set_ylabel("K_t [N m/A]")
    axes[2].set_xlabel("operating time [min] (accelerated heating)")
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("PMSM torque-sensorless torque control under magnet heating (seed 001 Fig. 9-6), "
                 "measured by the rig's torque sensor", fontsize=10)
    return _save(fig, out_png)


_KINDS = {"ripple": plot_ripple, "cogging": plot_cogging, "spectra": plot_spectra, "heating": plot_heating}

if __name__ == "__main__":
    if len(sys.argv) != 5 or sys.argv[1] not in _KINDS:
        sys.exit("usage: python -m drive_rig.pmsm_compensation_figures {ripple|cogging|spectra|heating} "
                 "BAG_WITHOUT BAG_WITH OUT.png")
    print(_KINDS[sys.argv[1]](*sys.argv[2:]))
