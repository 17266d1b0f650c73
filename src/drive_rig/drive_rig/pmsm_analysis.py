"""Findings of seed 003's pulsating-torque experiments (issue 4, experiments 2-4), from the recording.

Registered with :mod:`drive_rig.analysis` under the names the scenarios use
(``pmsm_ripple``, ``pmsm_cogging``, ``pmsm_spectra``); :func:`compare_ripple`,
:func:`compare_cogging` and :func:`compare_spectra` set a run with compensation beside one
without (the paper's figures always show both).

Ripple at an order: the shaft angle is recorded, so the amplitude of a signal at ``k`` cycles
per mechanical revolution is measured by demodulating with the recorded angle,
``A_k = 2 |sum h_i (y_i - ybar) exp(-j k theta_m,i)| / sum h_i`` (Hann weights ``h``): exact for
a pure line over whole periods, little leakage otherwise, and valid during a speed ramp.
For the Grčar machine (p = 4, N_c = lcm(Ns, 2p) = 24) the 6th and 12th electrical orders of the
flux harmonics are the mechanical orders 24 and 48 — the cogging orders too.

Spectra (Fig. 5): single-sided amplitude spectra, Hann window, amplitude-corrected
(``2 |X(f)| / sum h``) so a line's peak reads its amplitude.
"""

from __future__ import annotations

import math

import numpy as np

from drive_core.machines import load_machine_with_overrides

from .analysis import _ANALYSES
from .bagio import read_bag

__all__ = ["order_amplitude", "amplitude_spectrum", "ripple_metrics", "analyse_bag", "compare_ripple",
           "compare_cogging", "compare_spectra", "spectrum_of"]

ORDERS = (24, 48)   # mechanical orders of the 6th/12th flux harmonics and of the cogging


def order_amplitude(y: np.ndarray, theta_m: np.ndarray, k: float) -> float:
    """Amplitude of ``y`` at ``k`` cycles per mechanical revolution (module docstring)."""
    y = np.asarray(y, float)
    h = np.hanning(len(y))
    return float(2.0 * abs(np.sum(h * (y - y.mean()) * np.exp(-1j * k * np.asarray(theta_m)))) / np.sum(h))


def amplitude_spectrum(y: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(f [Hz], amplitude)`` of ``y`` sampled every ``dt`` s (Hann, amplitude-corrected, mean removed)."""
    y = np.asarray(y, float)
    h = np.hanning(len(y))
    X = np.fft.rfft(h * (y - y.mean()))
    return np.fft.rfftfreq(len(y), dt), 2.0 * np.abs(X) / np.sum(h)


def _window(td, t0, t1):
    return (td.t >= t0) & (td.t <= t1)


def ripple_metrics(t, y, t_theta, theta, t0, t1) -> dict:
    """Mean, standard deviation, peak to peak and the order-24/48 amplitudes of ``y`` over ``[t0, t1]``."""
    sel = (t >= t0) & (t <= t1)
    ys = y[sel]
    th = np.interp(t[sel], t_theta, theta)
    d = {"mean": float(np.mean(ys)), "std": float(np.std(ys)), "pp": float(np.ptp(ys))}
    for k in ORDERS:
        d[f"A{k}"] = order_amplitude(ys, th, k)
    return d


def _fmt(name, d, unit):
    return (f"{name}: mean {d['mean']:.4f} {unit}, std {d['std']:.4f}, peak to peak {d['pp']:.4f}, "
            f"24/rev {d['A24']:.4f}, 48/rev {d['A48']:.4f} {unit}")


def _signals(rec):
    """(name, unit, t, y) of the ripple signals present: speed, measured torque, estimated torque."""
    sh = rec.topic("shaft")
    out = [("speed", "rad/s", sh.t, sh.velocity)]
    if sh.effort is not None and len(sh.effort) and np.all(np.isfinite(sh.effort)):
        out.append(("air-gap torque (torque sensor)", "N m", sh.t, sh.effort))
    if rec.has("torque_estimate"):
        te = rec.topic("torque_estimate")
        out.append(("estimated torque (13)", "N m", te.t, te.torque_z))
    return out


def _pmsm_ripple(scenario, rec, t, w, cfg, out):
    """Experiment 2 (Fig. 4): torque and speed ripple in ``[t0, t1]``."""
    t0, t1 = float(cfg["t0"]), float(cfg["t1"])
    sh = rec.topic("shaft")
    res = {}
    out["lines"].append(f"ripple over [{t0:g}, {t1:g}] s (24/rev, 48/rev = 6th, 12th electrical):")
    for name, unit, tt, y in _signals(rec):
        d = ripple_metrics(tt, y, sh.t, sh.position, t0, t1)
        res[name] = d
        out["lines"].append("  " + _fmt(name, d, unit))
    if rec.has("flux_coefficients_q"):
        q = rec.topic("flux_coefficients_q")
        sel = _window(q, t0, t1)
        res["flux_estimate"] = {"Psi_q0": float(np.mean(q.x[sel])), "Psi_q6": float(np.mean(q.y[sel])),
                                "Psi_q12": float(np.mean(q.z[sel]))}
        f = res["flux_estimate"]
        out["lines"].append(f"  flux estimate: Psi_q0 {f['Psi_q0'] * 1e3:.3f}, Psi_q6 {f['Psi_q6'] * 1e3:.4f}, "
                            f"Psi_q12 {f['Psi_q12'] * 1e3:.4f} mVs")
    out["metrics"]["pmsm_ripple"] = res


def _pmsm_cogging(scenario, rec, t, w, cfg, out):
    """Experiment 3 (Fig. 2): speed oscillation in each plateau window ``[t0, t1, speed]``
    (linear trend removed: the reference may still be settling)."""
    sh = rec.topic("shaft")
    rows = []
    out["lines"].append("speed oscillation per plateau (second half; linear trend removed):")
    for t0, t1, v in cfg["windows"]:
        sel = (sh.t >= t0) & (sh.t <= t1)
        tt, y, th = sh.t[sel], sh.velocity[sel], sh.position[sel]
        yd = y - np.polyval(np.polyfit(tt, y, 1), tt)
        d = {"speed": float(v), "mean": float(np.mean(y)), "std": float(np.std(yd)), "pp": float(np.ptp(yd))}
        for k in ORDERS:
            d[f"A{k}"] = order_amplitude(yd, th, k)
        if sh.effort is not None and len(sh.effort) and np.all(np.isfinite(sh.effort[sel])):
            d["torque_A24"] = order_amplitude(sh.effort[sel], th, 24)
        rows.append(d)
        out["lines"].append(f"  {v:g} rad/s (mean {d['mean']:.3f}): std {d['std']:.4f} rad/s, peak to peak "
                            f"{d['pp']:.4f}, 24/rev {d['A24']:.4f}, 48/rev {d['A48']:.4f} rad/s")
    out["metrics"]["pmsm_cogging"] = {"plateaus": rows}


def spectrum_of(rec, key: str, field: str, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude spectrum of ``rec.topic(key).field`` over ``[t0, t1]``."""
    td = rec.topic(key)
    sel = _window(td, t0, t1)
    tt = td.t[sel]
    return amplitude_spectrum(getattr(td, field)[sel], float(np.median(np.diff(tt))))


def _pmsm_spectra(scenario, rec, t, w, cfg, out):
    """Experiment 4 (Fig. 5): line amplitudes of the estimated torque and the speed at the
    multiples of the electrical frequency over ``[t0, t1]`` (the spectra themselves:
    :func:`spectrum_of`, :func:`compare_spectra`)."""
    t0, t1 = float(cfg["t0"]), float(cfg["t1"])
    plant = scenario.nodes["plant"].config
    P = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).parameters
    sh = rec.topic("shaft")
    sel = _window(sh, t0, t1)
    w_m = float(np.mean(sh.velocity[sel]))
    f_e = P.p * w_m / (2 * math.pi)
    res = {"speed": w_m, "f_electrical": f_e, "lines": {}}
    for name, key, field in (("estimated torque", "torque_estimate", "torque_z"), ("speed", "shaft", "velocity")):
        f, A = spectrum_of(rec, key, field, t0, t1)
        lines = {}
        for n in (1, 2, 3, 6, 12, 18, 24):
            i = int(np.argmin(np.abs(f - n * f_e)))
            lines[n] = float(np.max(A[max(i - 1, 0):i + 2]))
        res["lines"][name] = lines
        out["lines"].append(f"{name} lines at n x f_e ({f_e:.3f} Hz): " +
                            ", ".join(f"{n}: {a:.2e}" for n, a in lines.items()))
    out["metrics"]["pmsm_spectra"] = res


def _pmsm_kt_heating(scenario, rec, t, w, cfg, out):
    """Experiment 6 (seed 001 Fig. 9-6): the measured torque's error against the reference in
    consecutive ``window`` s, with the magnet temperature and the identified ``Psi^_q0``
    against the plant's ``s psi_pm`` at that temperature (``GRCAR_PMAC_EXTRAS`` thermal law)."""
    from drive_core.pmsm_params import grcar_pmac_extras

    T_ref, k, win = float(cfg["torque"]), float(cfg["thermal_speedup"]), float(cfg["window"])
    plant = scenario.nodes["plant"].config
    P = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).parameters
    th = grcar_pmac_extras().thermal
    sh, Tm = rec.topic("shaft"), rec.topic("temperature_rotor")
    q = rec.topic("flux_coefficients_q") if rec.has("flux_coefficients_q") else None
    edges = np.arange(float(cfg.get("t_start", 0.1)), sh.t[-1] + 1e-9, win)   # after the start transient
    rows = []
    for t0, t1 in zip(edges[:-1], edges[1:]):
        sel = (sh.t >= t0) & (sh.t < t1)
        T_mag = float(np.mean(Tm.temperature[(Tm.t >= t0) & (Tm.t < t1)]))
        r = {"t": float(0.5 * (t0 + t1)), "operating_time": float(0.5 * (t0 + t1) * k),
             "torque": float(np.mean(sh.effort[sel])), "speed": float(np.mean(sh.velocity[sel])),
             "T_magnet": T_mag, "Psi_q0_true": P.psi_pm * (1.0 + th.alpha_pm * (T_mag - th.T_ref))}
        r["error_pct"] = 100.0 * (r["torque"] / T_ref - 1.0)
        r["K_t_true"] = 1.5 * P.p * r["Psi_q0_true"]
        if q is not None:
            r["Psi_q0_hat"] = float(np.mean(q.x[(q.t >= t0) & (q.t < t1)]))
            r["K_t_hat"] = 1.5 * P.p * r["Psi_q0_hat"]
        rows.append(r)
    first, last = rows[0], rows[-1]
    worst = max(rows, key=lambda r: abs(r["error_pct"]))
    out["metrics"]["pmsm_kt_heating"] = {"rows": rows, "first": first, "last": last,
                                         "max_abs_error_pct": abs(worst["error_pct"])}
    out["lines"].append(f"torque {T_ref:g} N m over {sh.t[-1] * k / 60:.0f} min of operation (x{k:g} heating): "
                        f"magnet {first['T_magnet']:.1f} -> {last['T_magnet']:.1f} degC, measured torque "
                        f"{first['torque']:.3f} -> {last['torque']:.3f} N m, error {first['error_pct']:+.2f} % -> "
                        f"{last['error_pct']:+.2f} % (largest {worst['error_pct']:+.2f} %)")
    if q is not None:
        out["lines"].append(f"identified Psi^_q0 {last['Psi_q0_hat'] * 1e3:.3f} mVs vs plant "
                            f"{last['Psi_q0_true'] * 1e3:.3f} mVs at the end "
                            f"({100 * (last['Psi_q0_hat'] / last['Psi_q0_true'] - 1):+.2f} %)")


_ANALYSES["pmsm_kt_heating"] = _pmsm_kt_heating
_ANALYSES["pmsm_ripple"] = _pmsm_ripple
_ANALYSES["pmsm_cogging"] = _pmsm_cogging
_ANALYSES["pmsm_spectra"] = _pmsm_spectra


# --------------------------------------------------------------------- comparisons

def analyse_bag(bag):
    """``(scenario, recording, findings)`` of a bag, the scenario rebuilt from its description."""
    from . import scenarios
    from .analysis import analyse

    rec = read_bag(bag)
    desc = rec.description or {}
    sc = scenarios.make(desc["scenario"], **(desc.get("parameters") or {}))
    return sc, rec, analyse(sc, bag)


def compare_ripple(bag_without, bag_with) -> dict:
    """Experiment 2: ripple of each run and the reduction ``with / without`` per signal."""
    _, _, a = analyse_bag(bag_without)
    _, _, b = analyse_bag(bag_with)
    ra, rb = a["metrics"]["pmsm_ripple"], b["metrics"]["pmsm_ripple"]
    ratio = {name: {m: rb[name][m] / ra[name][m] for m in ("std", "pp", "A24", "A48") if ra[name][m] > 0}
             for name in ra if name in rb and name != "flux_estimate"}
    return {"without": ra, "with": rb, "ratio": ratio}


def compare_cogging(bag_without, bag_with) -> dict:
    """Experiment 3: the speed oscillation per plateau of each run and their ratio."""
    _, _, a = analyse_bag(bag_without)
    _, _, b = analyse_bag(bag_with)
    rows = []
    for pa, pb in zip(a["metrics"]["pmsm_cogging"]["plateaus"], b["metrics"]["pmsm_cogging"]["plateaus"]):
        rows.append({"speed": pa["speed"], "without": pa, "with": pb,
                     "ratio_std": pb["std"] / pa["std"], "ratio_A24": pb["A24"] / pa["A24"]})
    return {"plateaus": rows}


def compare_spectra(bag_without, bag_with, f_max: float = 200.0, floor_rel: float = 0.02) -> dict:
    """Experiment 4: both runs' spectra on the same grid and the largest amplification.

    A bin counts as amplified where the compensated amplitude exceeds the uncompensated one
    by more than ``floor_rel`` times the largest uncompensated line (bins at the noise floor
    are not compared); ``max_gain`` is the largest ratio ``with / without`` among bins where
    either is above that floor, ``amplified`` lists the bins above 1; ``noise_ratio`` compares
    the median amplitudes over the band (the noise floor)."""
    sa, ra, _ = analyse_bag(bag_without)
    sb, rb, _ = analyse_bag(bag_with)
    out = {}
    for name, key, field in (("estimated torque", "torque_estimate", "torque_z"), ("speed", "shaft", "velocity")):
        t0a, t1a = sa.analysis["pmsm_spectra"]["t0"], sa.analysis["pmsm_spectra"]["t1"]
        t0b, t1b = sb.analysis["pmsm_spectra"]["t0"], sb.analysis["pmsm_spectra"]["t1"]
        fa, Aa = spectrum_of(ra, key, field, t0a, t1a)
        fb, Ab = spectrum_of(rb, key, field, t0b, t1b)
        n = min(len(fa), len(fb))
        fa, Aa, Ab = fa[:n], Aa[:n], Ab[:n]
        band = (fa > 0.5) & (fa <= f_max)
        floor = floor_rel * float(np.max(Aa[band]))
        sig = band & ((Aa > floor) | (Ab > floor))
        gain = Ab[sig] / np.maximum(Aa[sig], floor)
        amplified = [(float(f), float(x)) for f, x in zip(fa[sig], gain) if x > 1.0]
        out[name] = {"f": fa, "without": Aa, "with": Ab, "floor": floor,
                     "max_gain": float(np.max(gain)) if len(gain) else 0.0, "amplified": amplified,
                     # below the floor: the noise level, median amplitude over the band
                     "noise_ratio": float(np.median(Ab[band]) / np.median(Aa[band])),
                     "peak_without": float(np.max(Aa[band])), "peak_with": float(np.max(Ab[band]))}
    return out
