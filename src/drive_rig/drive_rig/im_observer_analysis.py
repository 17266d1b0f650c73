"""Findings of the ``im_observers`` experiment (seed 001 §9.2.2, §9.3.2) from its recording.

``im_observers`` (registered into :data:`drive_rig.analysis._ANALYSES`): once the speed has
settled (``t >= t_settled``), the MRAS speed estimate against the measured shaft speed
(mean and RMS error, and the error relative to the slip the loaded machine needs), the
MRAS rotor resistance at the end, and the Gopinath flux estimate's magnitude (mean, ripple).
"""

from __future__ import annotations

import numpy as np


def _im_observers(scenario, rec, t, w, cfg, out):
    t0 = cfg["t_settled"]
    d = {}
    if rec.has("mras_estimate"):
        m = rec.topic("mras_estimate")
        sel = m.t >= t0
        w_meas = np.interp(m.t[sel], t, w)
        err = m.x[sel] - w_meas
        d.update(mras_mean_error=float(np.mean(err)), mras_rms_error=float(np.sqrt(np.mean(err ** 2))),
                 speed=float(np.mean(w_meas)), mras_Rr_end=float(m.y[-1]))
        out["lines"].append(f"MRAS speed (no sensor): mean error {d['mras_mean_error']:+.3f} rad/s, rms "
                            f"{d['mras_rms_error']:.3f} rad/s at {d['speed']:.1f} rad/s; its Rr at the end "
                            f"{d['mras_Rr_end']:.3f} ohm")
    if rec.has("rotor_flux_estimate"):
        f = rec.topic("rotor_flux_estimate")
        sel = f.t >= t0
        d.update(flux_mean=float(np.mean(f.z[sel])), flux_ptp=float(np.ptp(f.z[sel])))
        out["lines"].append(f"Gopinath rotor flux |psi_r|: {d['flux_mean']:.4f} V s mean, "
                            f"{d['flux_ptp']:.4f} V s peak to peak")
    out["metrics"]["im_observers"] = d


def register(analyses: dict) -> None:
    """Add this module's analyses to ``analyses`` (drive_rig.analysis._ANALYSES)."""
    analyses["im_observers"] = _im_observers
