"""Rotor-resistance sensitivity of the Gopinath flux observer (seed 001, eqs. (9.13)-(9.15)).

For the rig's induction motor, the steady-state error of the rotor-flux estimate when the
true rotor resistance is ``1 + epsilon`` times the observer's (``epsilon = 0.3``, the
example of seed 001), across the stator frequency at rated slip: the open-loop current
model against the skew-symmetric pole placement (9.14) for weights ``W`` within and beyond
the bound (9.15) and against poles proportional to the motor's. The same sweep with a
stator-resistance error shows what bounds ``W`` from above: the larger ``W``, the more the
observer leans on the stator (voltage) equation.

``python -m drive_rig.flux_observer_figure [--out DIR]`` writes
``flux_observer_sensitivity.png`` and ``.md`` (the table) into ``DIR`` (default
``docs/figures``).
"""

from __future__ import annotations

import argparse
import cmath
import math
from pathlib import Path

import numpy as np

from drive_core.machines import load_machine
from drive_estimators.rotor_flux_observer import steady_state_flux_ratio

EPSILON = 0.3
CASES = (("current_model", 0.0, "current model (no observer correction)"),
         ("skew", 1.0, "skew-symmetric (9.14), W = 1"),
         ("skew", 3.0, "skew-symmetric (9.14), W = 3 (< 1/epsilon)"),
         ("skew", 10.0, "skew-symmetric (9.14), W = 10 (> 1/epsilon)"),
         ("proportional", 3.0, "poles 4 x the motor's"))
TABLE_FREQS = (2.0, 5.0, 10.0, 25.0, 50.0)


def sweep(machine: str = "aeg_eam90sy4", f_slip: float = 3.0, epsilon: float = EPSILON,
          freqs=None) -> dict:
    """Flux magnitude error [-] and angle error [rad] per case, for an Rr and an Rs error."""
    p = load_machine(machine).parameters
    freqs = np.linspace(1.0, 50.0, 99) if freqs is None else np.asarray(freqs, dtype=float)
    out = {"f": freqs, "cases": {}}
    for design, W, label in CASES:
        row = {}
        for which, kw in (("Rr", {"Rr_true": (1 + epsilon) * p.Rr}),
                          ("Rs", {"Rs_true": (1 + epsilon) * p.Rs})):
            q = np.array([steady_state_flux_ratio(p, 2 * math.pi * f, 2 * math.pi * f_slip,
                                                  design, W, **kw) for f in freqs])
            row[which] = (np.abs(q) - 1.0, np.array([cmath.phase(z) for z in q]))
        out["cases"][label] = row
    return out


def write(out_dir: Path) -> tuple[Path, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    data = sweep()
    f = data["f"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for label, row in data["cases"].items():
        for col, which in enumerate(("Rr", "Rs")):
            mag, ang = row[which]
            axes[0, col].plot(f, 100 * mag, label=label)
            axes[1, col].plot(f, np.degrees(ang), label=label)
    for col, which in enumerate(("Rr", "Rs")):
        axes[0, col].set_title(f"true {which} = {1 + EPSILON:g} x observer's")
        axes[0, col].set_ylabel("flux magnitude error [%]")
        axes[1, col].set_ylabel("flux angle error [deg]")
        axes[1, col].set_xlabel("stator frequency [Hz] (slip 3 Hz)")
        for r in (0, 1):
            axes[r, col].grid(True, alpha=0.3)
            axes[r, col].axhline(0, color="k", lw=0.5)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Gopinath rotor-flux observer, steady-state sensitivity (seed 001, eqs. 9.10-9.15)")
    fig.tight_layout()
    png = out_dir / "flux_observer_sensitivity.png"
    fig.savefig(png, dpi=90)
    plt.close(fig)

    tab = sweep(freqs=TABLE_FREQS)
    lines = [f"Rotor-flux estimate error at rated slip (3 Hz) with the true Rr (left) or Rs (right) "
             f"{100 * EPSILON:g} % above the observer's: magnitude [%] / angle [deg].", "",
             "| design | " + " | ".join(f"Rr, {x:g} Hz" for x in TABLE_FREQS) + " | "
             + " | ".join(f"Rs, {x:g} Hz" for x in TABLE_FREQS) + " |",
             "|---|" + "---|" * (2 * len(TABLE_FREQS))]
    for label, row in tab["cases"].items():
        cells = []
        for which in ("Rr", "Rs"):
            mag, ang = row[which]
            cells += [f"{100 * m:+.1f} / {math.degrees(a):+.1f}" for m, a in zip(mag, ang)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    md = out_dir / "flux_observer_sensitivity.md"
    md.write_text("\n".join(lines) + "\n")
    return png, md


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = ap.parse_args(argv)
    png, md = write(args.out)
    print(f"figure: {png}\ntable:  {md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
