"""Seed 002 consistency report: its datasheet values and step-response claims, checked.

Two parts (``rig report seed002``):

1. **Datasheet consistency** (:func:`datasheet_checks`, pure arithmetic on the seed's Table 1
   as loaded from the literal machine file ``festo_emms_as_70_seed``): torque vs EMF
   constant, the no-load speed and current the seed's own model gives at the rated voltage
   (seed 002 eqs. (1)-(3) in steady state), the damping estimate, the rated current, the
   unit conversion and the transfer-function coefficients.
2. **Step-response claims** (:func:`claim_rows`): the seed's Table 2 against rig recordings
   of the seed's literal parameters (the scenarios ``seed_open_loop_step`` and
   ``seed_closed_loop_step``, run composed) and against eq. (3) itself: which claims the
   seed's own model supports, with the numbers.

The verdict of a claim: **supported** when the seed's own model (eq. (3), or the recording
of it) reproduces it within ``TOLERANCE`` (25 %, generous for "approximately"), **not
supported** otherwise; closed-loop timing is **reachable** only (the seed gives no PID
gains; the rig's gains are designed to its claims, ``drive_control.dc_cascade.seed_pid_gains``).

:func:`write_report` writes ``seed002_report.md`` and ``seed002_report.png``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drive_core.errors import RigError
from drive_core.machines import load_machine

__all__ = ["SEED_CLAIMS", "Check", "datasheet_checks", "claim_rows", "run_recordings", "write_report",
           "TOLERANCE"]

RPM = 2.0 * math.pi / 60.0
TOLERANCE = 0.25

#: What seed 002 states besides its Table 1 machine parameters (text and Table 2).
SEED_CLAIMS = {
    "no_load_speed_rpm": 4100.0,          # Table 1
    "no_load_speed_rad_s": 429.7,         # text: "approximately 429.7 rad/s"
    "no_load_current": 2.6,               # Table 1, I0 [A]
    "tf_constant": 0.46645,               # text: B R + Ke Kt
    "tf_s_coefficient": 0.0005346,        # text: J R + B L
    "tf_s2_coefficient": 9.2736e-7,       # text: J L
    "back_emf": 214.6,                    # Table 2, both loops [V]
    "open_current": 2.6,                  # Table 2, open loop, no load [A]
}


@dataclass(frozen=True)
class Check:
    """One datasheet consistency check."""

    name: str
    seed_value: float
    derived_value: float
    unit: str
    consistent: bool
    explanation: str

    @property
    def ratio(self) -> float:
        return self.seed_value / self.derived_value if self.derived_value else math.nan


def datasheet_checks(machine: str = "festo_emms_as_70_seed") -> list[Check]:
    """The consistency checks of the seed's Table 1 (see the module docstring).

    Parameters
    ----------
    machine : str
        The literal machine file (its ``parameters`` and ``rated`` are the seed's Table 1).

    Returns
    -------
    list of Check
    """
    spec = load_machine(machine)
    p, r = spec.parameters, spec.rated
    if r.V is None or r.T is None:
        raise RigError(f"seed002 report: machine {machine!r} lacks rated V or T")
    c = SEED_CLAIMS
    V, I0, w0 = r.V, c["no_load_current"], c["no_load_speed_rpm"] * RPM
    den0 = p.B * p.R + p.Ke * p.Kt
    w_model = V * p.Kt / den0                         # eq. (3) DC gain times V
    i_model = p.B * w_model / p.Kt                    # eq. (2) steady state, no load
    k_consistent = (V - p.R * I0) / w0                # eq. (1) at the nameplate no-load point
    out = [
        Check("Kt / Ke (SI DC machine: 1)", p.Kt / p.Ke, 1.0, "-", abs(p.Kt / p.Ke - 1.0) < 0.02,
              f"Kt/Ke = {p.Kt:g}/{p.Ke:g} = {p.Kt / p.Ke:.4f}, which is sqrt(3) = {math.sqrt(3):.4f} to "
              f"{abs(p.Kt / p.Ke / math.sqrt(3) - 1) * 100:.2f} %: a line-to-line vs phase value of a "
              f"three-phase servo datasheet. Power balance e i = T w needs Kt = Ke."),
        Check("no-load speed at V_r [rad/s]", w0, w_model, "rad/s", abs(w_model / w0 - 1.0) < 0.02,
              f"eq. (3) at DC: w = V Kt/(B R + Ke Kt) = {V:g}*{p.Kt:g}/{den0:.5f} = {w_model:.1f} rad/s "
              f"({w_model / RPM:.0f} r/min), not the stated {c['no_load_speed_rpm']:g} r/min = {w0:.2f} rad/s"),
        Check("no-load voltage balance R I0 + Ke w0 [V]", V, p.R * I0 + p.Ke * w0, "V",
              abs((p.R * I0 + p.Ke * w0) / V - 1.0) < 0.02,
              f"eq. (1) in steady state at the nameplate no-load point: {p.R:g}*{I0:g} + {p.Ke:g}*{w0:.2f} = "
              f"{p.R * I0 + p.Ke * w0:.1f} V, not V_r = {V:g} V; k = (V - R I0)/w0 = {k_consistent:.6f} V s/rad "
              f"would close it"),
        Check("no-load current at V_r [A]", I0, i_model, "A", abs(i_model / I0 - 1.0) < 0.05,
              f"eq. (2) in steady state at the model's no-load speed: B w/Kt = {p.B:g}*{w_model:.1f}/{p.Kt:g} = "
              f"{i_model:.2f} A, not I0 = {I0:g} A (at 4100 r/min it would be {p.B * w0 / p.Kt:.3f} A)"),
        Check("damping B [N m s/rad]", p.B, k_consistent * I0 / w0, "N m s/rad",
              abs(p.B / (k_consistent * I0 / w0) - 1.0) < 0.02,
              f"B = {p.B:g} is T_r/w0 = {r.T:g}/{c['no_load_speed_rad_s']:g} = "
              f"{r.T / c['no_load_speed_rad_s']:.5f}: the whole rated torque as viscous friction at no-load "
              f"speed. The no-load current gives k I0/w0 = {k_consistent * I0 / w0:.5f} (all friction "
              f"viscous, consistent k) instead"),
        Check("rated current T_r/Kt [A]", r.T / p.Kt, r.T / k_consistent, "A",
              abs(p.Kt / k_consistent - 1.0) < 0.02,
              f"T_r/Kt = {r.T / p.Kt:.3f} A with the seed's Kt; {r.T / k_consistent:.3f} A with the consistent "
              f"k = {k_consistent:.6f}"),
        Check("4100 r/min in rad/s", c["no_load_speed_rad_s"], w0, "rad/s",
              abs(c["no_load_speed_rad_s"] / w0 - 1.0) < 0.002,
              f"2 pi 4100/60 = {w0:.3f} rad/s; the seed writes {c['no_load_speed_rad_s']:g} "
              f"({(c['no_load_speed_rad_s'] / w0 - 1) * 100:+.2f} %)"),
        Check("eq. (3) constant B R + Ke Kt", c["tf_constant"], den0, "-", abs(c["tf_constant"] / den0 - 1) < 1e-3,
              f"{p.B:g}*{p.R:g} + {p.Ke:g}*{p.Kt:g} = {den0:.5f}; the seed writes {c['tf_constant']:g} "
              f"(arithmetic slip of {(c['tf_constant'] / den0 - 1) * 100:+.3f} %)"),
        Check("eq. (3) coefficient J R + B L", c["tf_s_coefficient"], p.J * p.R + p.B * p.L, "-",
              abs(c["tf_s_coefficient"] / (p.J * p.R + p.B * p.L) - 1) < 1e-3,
              f"{p.J:g}*{p.R:g} + {p.B:g}*{p.L:g} = {p.J * p.R + p.B * p.L:.7f}"),
        Check("eq. (3) coefficient J L", c["tf_s2_coefficient"], p.J * p.L, "-",
              abs(c["tf_s2_coefficient"] / (p.J * p.L) - 1) < 1e-3, f"{p.J:g}*{p.L:g} = {p.J * p.L:.5g}"),
    ]
    return out


def run_recordings(out_dir: Path, duration: float = 0.3) -> dict:
    """Run ``seed_open_loop_step`` and ``seed_closed_loop_step`` composed into ``out_dir``.

    Returns
    -------
    dict
        Per kind (``"open"``, ``"closed"``): ``scenario``, ``bag``, ``findings``
        (:func:`drive_rig.analysis.analyse`), and the steady state read from the recording:
        ``current`` [A], ``back_emf`` = v_a - R i_a [V], ``speed`` [rad/s] (mean of the last 20 ms).
    """
    from . import scenarios
    from .analysis import analyse
    from .bagio import read_bag
    from .experiment import run_composed

    out = {}
    for kind, name in (("open", "seed_open_loop_step"), ("closed", "seed_closed_loop_step")):
        sc = scenarios.make(name, duration=duration)
        bag = Path(out_dir) / f"{name}-composed"
        if bag.exists():
            import shutil

            shutil.rmtree(bag)
        run_composed(sc, bag)
        findings = analyse(sc, bag)
        rec = read_bag(bag)
        cur, vol, shaft = rec.topic("phase_currents"), rec.topic("phase_voltages"), rec.topic("shaft")
        t_end = shaft.t[-1]
        sel = lambda tt: tt >= t_end - 0.02  # noqa: E731
        R = load_machine(sc.nodes["plant"].config["machine"]).parameters.R
        i_ss = float(np.mean(cur.x[sel(cur.t)]))
        v_ss = float(np.mean(vol.x[sel(vol.t)]))
        out[kind] = {"scenario": sc, "bag": bag, "findings": findings, "current": i_ss,
                     "back_emf": v_ss - R * i_ss, "speed": float(np.mean(shaft.velocity[sel(shaft.t)])),
                     "t": shaft.t, "w": shaft.velocity}
    return out


def _verdict(model: float, claim: float) -> str:
    return "supported" if abs(model / claim - 1.0) <= TOLERANCE else "not supported"


def claim_rows(rec: dict) -> list[dict]:
    """Table 2 of the seed against the recordings and eq. (3) (see the module docstring)."""
    from .scenarios import make

    claimed_open = make("seed_open_loop_step").analysis["seed002"]["claimed"]
    claimed_closed = make("seed_closed_loop_step").analysis["seed002"]["claimed"]
    rows = []
    o, c = rec["open"], rec["closed"]
    mo, mc = o["findings"]["metrics"], c["findings"]["metrics"]
    po, pc = mo["seed002_prediction"], mc["seed002_prediction"]
    for key, label in (("rise_time", "open-loop rise time (10-90 %) [s]"),
                       ("settling_time", "open-loop settling time (2 %) [s]")):
        rows.append({"claim": label, "seed": claimed_open[key], "recording": mo["step"][key],
                     "model": po[key], "verdict": _verdict(po[key], claimed_open[key]),
                     "note": f"claim is {claimed_open[key] / po[key]:.0f} x what eq. (3) gives"})
    rows.append({"claim": "open-loop overshoot [%] ('not significant')", "seed": 0.0,
                 "recording": mo["step"]["overshoot_percent"], "model": po["overshoot_percent"],
                 "verdict": "supported" if po["overshoot_percent"] < 2.0 else "not supported",
                 "note": "eq. (3) is underdamped"})
    w0 = SEED_CLAIMS["no_load_speed_rpm"] * RPM
    rows.append({"claim": "open-loop steady speed ('< setpoint'; nameplate no-load speed) [rad/s]",
                 "seed": w0, "recording": o["speed"], "model": po["final_value"],
                 "verdict": _verdict(po["final_value"], w0) if po["final_value"] < w0 * 1.02 else "not supported",
                 "note": f"{(po['final_value'] / w0 - 1) * 100:+.0f} % vs 4100 r/min"})
    p = load_machine("festo_emms_as_70_seed").parameters
    for r, label in ((o, "open-loop"), (c, "closed-loop")):
        rows.append({"claim": f"{label} back-EMF [V]", "seed": SEED_CLAIMS["back_emf"], "recording": r["back_emf"],
                     "model": p.Ke * r["speed"],
                     "verdict": "supported" if abs(r["back_emf"] / SEED_CLAIMS["back_emf"] - 1) < 0.02
                     else "not supported", "note": "model: Ke times the recorded speed"})
    rows.append({"claim": "open-loop no-load current [A]", "seed": SEED_CLAIMS["open_current"],
                 "recording": o["current"], "model": p.B * po["final_value"] / p.Kt,
                 "verdict": "supported" if abs(o["current"] / SEED_CLAIMS["open_current"] - 1) < 0.05
                 else "not supported", "note": "model: B w / Kt at the model's no-load speed"})
    rows.append({"claim": "closed-loop current at 4100 r/min, no load [A] (vs I0)", "seed": SEED_CLAIMS["no_load_current"],
                 "recording": c["current"], "model": p.B * w0 / p.Kt,
                 "verdict": "supported" if abs(c["current"] / SEED_CLAIMS["no_load_current"] - 1) < 0.05
                 else "not supported", "note": "model: B w0 / Kt; the 2.6 A fits the regulated speed"})
    for key, label in (("rise_time", "closed-loop rise time [s]"), ("settling_time", "closed-loop settling time [s]"),
                       ("overshoot", "closed-loop overshoot [%]")):
        mkey = "overshoot_percent" if key == "overshoot" else key
        ok = abs(mc["step"][mkey] / claimed_closed[key] - 1.0) <= TOLERANCE
        rows.append({"claim": label, "seed": claimed_closed[key], "recording": mc["step"][mkey],
                     "model": pc[mkey], "verdict": "reachable" if ok else "not reached",
                     "note": "no gains in the seed; the rig's PID is designed to the claims"})
    rows.append({"claim": "closed-loop steady-state error [rad/s]", "seed": 0.0,
                 "recording": mc["step"]["steady_state_error"], "model": pc.get("steady_state_error") or 0.0,
                 "verdict": "supported" if abs(mc["step"]["steady_state_error"]) < 0.01 * w0 else "not supported",
                 "note": "integral action"})
    return rows


def _fmt(v: float, label: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if label.endswith("[s]"):
        return f"{v * 1e3:.3g} ms"
    return f"{v:.4g}"


def markdown(checks: list[Check], rows: list[dict]) -> str:
    """The report text."""
    lines = ["# Seed 002 (FESTO EMMS-AS-70 DC servo): consistency report", "",
             "Generated by `rig report seed002` (`drive_rig.seed002_report`). Machine file "
             "`festo_emms_as_70_seed` = the seed's Table 1; recordings are composed runs of "
             "`seed_open_loop_step` and `seed_closed_loop_step` on it.", "",
             "## Datasheet values (Table 1): mutual consistency", "",
             "| check | seed | from the seed's own equations | consistent | how |", "|---|---|---|---|---|"]
    for ch in checks:
        lines.append(f"| {ch.name} | {ch.seed_value:.6g} | {ch.derived_value:.6g} | "
                     f"{'yes' if ch.consistent else '**no**'} | {ch.explanation} |")
    lines += ["", "## Step-response claims (Table 2) against recordings and eq. (3)", "",
              f"Verdict: *supported* = the seed's own model reproduces the claim within "
              f"{TOLERANCE * 100:.0f} %; *reachable* = closed-loop timing met by a PID the rig designed "
              f"(the seed gives no gains).", "",
              "| claim | seed | rig recording | seed's model (eq. (3)) | verdict | note |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['claim']} | {_fmt(r['seed'], r['claim'])} | {_fmt(r['recording'], r['claim'])} | "
                     f"{_fmt(r['model'], r['claim'])} | {r['verdict']} | {r['note']} |")
    bad = [c.name for c in checks if not c.consistent]
    sup = [r["claim"] for r in rows if r["verdict"] in ("supported", "reachable")]
    nsup = [r["claim"] for r in rows if r["verdict"] in ("not supported", "not reached")]
    lines += ["", "## Summary", "",
              f"- inconsistent datasheet values: {'; '.join(bad)}",
              f"- claims the seed's own model supports (or a designed PID reaches): {'; '.join(sup)}",
              f"- claims it does not support: {'; '.join(nsup)}", "",
              "![seed 002 report](seed002_report.png)", ""]
    return "\n".join(lines)


def plot(rec: dict, out_png: Path) -> Path:
    """Both recorded steps beside eq. (3) and the claimed times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .metrics import transfer_function_step

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    for ax, kind, title in zip(axes, ("open", "closed"), ("open loop, 360 V", "closed loop (PID) to 4100 r/min")):
        r = rec[kind]
        tf = r["findings"]["seed002_tf"]
        claimed = r["findings"]["metrics"]["seed002_claimed"]
        t0 = tf["t0"]
        s = r["t"] >= t0
        ax.plot((r["t"][s] - t0) * 1e3, r["w"][s], label="rig recording (seed parameters)")
        tp, yp = transfer_function_step(np.array(tf["num"]), np.array(tf["den"]), float(r["t"][-1] - t0),
                                        n=4001, amplitude=tf["amplitude"])
        ax.plot(tp * 1e3, yp, "--", label="seed eq. (3)" if kind == "open" else "eq. (3) with the PID")
        for key, style in (("rise_time", ":"), ("settling_time", "-.")):
            if key in claimed:
                ax.axvline(claimed[key] * 1e3, color="k", ls=style, lw=0.8,
                           label=f"claimed {key.replace('_', ' ')} {claimed[key] * 1e3:g} ms")
        ax.axhline(SEED_CLAIMS["no_load_speed_rpm"] * RPM, color="gray", lw=0.6, label="4100 r/min")
        ax.set_xlabel("time after the step [ms]")
        ax.set_ylabel("speed [rad/s]")
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png


def write_report(out_dir: str | Path, duration: float = 0.3) -> tuple[Path, Path, list[Check], list[dict]]:
    """Run the recordings, check, write ``seed002_report.md`` and ``.png`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    checks = datasheet_checks()
    rec = run_recordings(out_dir, duration=duration)
    rows = claim_rows(rec)
    png = plot(rec, out_dir / "seed002_report.png")
    md = out_dir / "seed002_report.md"
    md.write_text(markdown(checks, rows))
    return md, png, checks, rows
