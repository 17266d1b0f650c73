"""Speed-accuracy characteristics of the sensorless IRFOC across speed and load (seed 001 Fig. 9-16).

Seed 001 §9.3.2 judges a speed-sensorless drive by its steady speed error against the load
at several speed commands, with the model's rotor resistance right and wrong (Fig. 9-16:
"the rotor resistance decides the accuracy"). The rig has that characteristic for the
slip-frequency drive (:func:`drive_rig.im_identification_figures.slip_drive_speeds`, core
level); this module measures it for seed 000's sensorless IRFOC with the simulated motor,
through the IRFOC's public stage parameters only, as composed rig runs:

* scenario ``im_speed_accuracy`` (registered into :mod:`drive_rig.scenarios`): the IM rig
  (``im_plant``, ``irfoc_controller``, supervisor) brought to a speed command, then a
  staircase of load-machine torques, each held ``t_level`` s. ``Rr_factor`` is the plant's
  rotor resistance over the controller's (1.3: a rotor 30 % hotter than the model).
  ``ideal_rotor`` (default) takes the plant's thermal and deep-bar models off and the
  controller's estimator with them (``estimator: none``), so the rotor resistance is the
  machine file's constant times ``Rr_factor``: the detuning is exactly what the parameter
  says. With ``ideal_rotor`` false the full plant runs under the global estimator (Fig. 5 of
  seed 000), whose thermal model then starts 30 % off.
* analysis ``speed_accuracy``: per load level, the mean measured speed (encoder) and the
  simulated motor's estimate (``current_reference.z``) over the level's last ``t_mean`` s,
  the error against the command in r/min and in % of the synchronous speed at 50 Hz.
* :func:`speed_accuracy_grid` runs a grid of speeds (tuned and detuned) and
  :func:`write_figure` draws it beside the slip-frequency drive's characteristic
  (``python -m drive_rig.speed_accuracy [OUT_DIR]``: ``im_irfoc_speed_accuracy.png``/``.md``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from drive_core.errors import ParameterError
from drive_core.machines import load_machine_with_overrides

from .scenarios import RPM, Scenario, _args, _im_rig, scenario

__all__ = ["im_speed_accuracy", "speed_accuracy_grid", "write_figure", "register"]


def _levels(t_start: float, t_level: float, loads) -> list[tuple[float, float, float]]:
    """``(t_begin, t_end, load)`` of each load level."""
    return [(t_start + j * t_level, t_start + (j + 1) * t_level, float(T)) for j, T in enumerate(loads)]


@scenario
def im_speed_accuracy(speed: float = 1000 * RPM, loads: list = None, Rr_factor: float = 1.0,
                      ideal_rotor: bool = True, t_start: float = 1.0, t_level: float = 0.6, t_mean: float = 0.2,
                      dt: float = 2e-4, seed: int = 0, machine: str = "aeg_eam90sy4") -> Scenario:
    """Seed 001 Fig. 9-16 under seed 000's sensorless IRFOC: steady speed error against load at one speed command, tuned or with the plant's Rr x Rr_factor (-p Rr_factor=1.3).

    Reference ramped 0 -> ``speed`` over [0.1, 0.1 + ramp] (``ramp`` = 0.4 s at 1500 r/min,
    proportional below); from ``t_start`` the load machine applies each torque of ``loads``
    [N m] (default 0, 2, 4, 6.7 = rated) for ``t_level`` s; the analysis averages the last
    ``t_mean`` s of each level. ``ideal_rotor`` (default true): plant without thermal and
    deep-bar models, controller without its estimator (module docstring).
    """
    args = _args()
    loads = [0.0, 2.0, 4.0, 6.7] if loads is None else loads
    if not isinstance(loads, list) or not loads or not all(
            isinstance(T, (int, float)) and not isinstance(T, bool) and math.isfinite(T) for T in loads):
        raise ParameterError(f"scenario im_speed_accuracy: loads must be a non-empty list of numbers [N m], got {loads!r}")
    if not (0.0 < t_mean <= t_level):
        raise ParameterError(f"scenario im_speed_accuracy: need 0 < t_mean <= t_level, got {t_mean!r}, {t_level!r}")
    if not (isinstance(Rr_factor, float) and 0.2 <= Rr_factor <= 5.0):
        raise ParameterError(f"scenario im_speed_accuracy: Rr_factor must be in [0.2, 5], got {Rr_factor!r}")
    ramp = 0.4 * max(abs(speed) / (1500 * RPM), 0.1)
    if not t_start >= 0.1 + ramp + 0.2:
        raise ParameterError(f"scenario im_speed_accuracy: t_start must leave 0.2 s after the ramp "
                             f"(>= {0.1 + ramp + 0.2:.3g} s), got {t_start!r}")
    levels = _levels(t_start, t_level, loads)
    duration = levels[-1][1]
    Rr = load_machine_with_overrides(machine, "").parameters.Rr
    plant_ovr = json.dumps({"parameters": {"Rr": Rr_factor * Rr}}) if Rr_factor != 1.0 else ""
    points = [[0.0, 0.0]] + [[a, T] for a, _, T in levels]
    sc = _im_rig("im_speed_accuracy", f"IRFOC speed accuracy at {speed / RPM:g} r/min, loads "
                 f"{', '.join(f'{T:g}' for T in loads)} N m, plant Rr x {Rr_factor:g}"
                 f"{' (ideal rotor)' if ideal_rotor else ''}",
                 duration=duration, dt=dt, seed=seed, machine=machine,
                 speed_profile={"kind": "ramp", "t0": 0.1, "t1": 0.1 + ramp, "v0": 0.0, "v1": speed},
                 load_profile={"kind": "steps", "points": points},
                 **({"thermal": False, "deep_bar": False, "estimator": "none"} if ideal_rotor else {}),
                 parameters=args,
                 analysis={"speed_accuracy": {"speed": speed, "levels": levels, "t_mean": t_mean,
                                              "Rr_factor": Rr_factor}})
    nodes = dict(sc.nodes)
    if plant_ovr:
        from .scenarios import NodeSpec

        for name in ("plant", "supervisor"):   # the truth side: the controller keeps the machine file's Rr
            n = nodes[name]
            nodes[name] = NodeSpec(n.package, n.executable, n.stage, config={**n.config, "machine_overrides": plant_ovr})
    return Scenario(name=sc.name, title=sc.title, duration=duration, nodes=nodes, parameters=args,
                    analysis=sc.analysis)


def _speed_accuracy(scenario, rec, t, w, cfg, out):
    """Per load level: mean measured and estimated speed over its last ``t_mean`` s, error
    against the command [r/min] and [% of the synchronous speed at 50 Hz, ``2 pi 50 / p``: the
    base of the slip-frequency drive's figure]."""
    plant = scenario.nodes["plant"].config
    rated = 2.0 * math.pi * 50.0 / load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).parameters.p
    w_ref = cfg["speed"]
    est = rec.topic("current_reference")
    rows = []
    for a, b, T in cfg["levels"]:
        s = (t >= b - cfg["t_mean"]) & (t < b)
        se = (est.t >= b - cfg["t_mean"]) & (est.t < b)
        w_m, w_e = float(np.mean(w[s])), float(np.mean(est.z[se]))
        rows.append({"load": T, "speed": w_m, "estimate": w_e, "error_rpm": (w_m - w_ref) / RPM,
                     "error_pct": 100.0 * (w_m - w_ref) / rated,
                     "estimate_error_rpm": (w_e - w_ref) / RPM})
    out["metrics"]["speed_accuracy"] = {"speed": w_ref, "Rr_factor": cfg["Rr_factor"], "base_speed": rated,
                                        "levels": rows}
    out["lines"].append(
        f"speed accuracy at {w_ref / RPM:g} r/min (plant Rr x {cfg['Rr_factor']:g}): "
        + "; ".join(f"{r['load']:g} N m: {r['error_rpm']:+.2f} r/min ({r['error_pct']:+.2f} % of {rated / RPM:.0f}), "
                    f"estimate {r['estimate_error_rpm']:+.2f}" for r in rows))


def register(analyses: dict) -> None:
    """Add this module's analysis to ``analyses`` (drive_rig.analysis._ANALYSES)."""
    analyses["speed_accuracy"] = _speed_accuracy


def speed_accuracy_grid(speeds_rpm=(300.0, 750.0, 1200.0, 1500.0), loads=(0.0, 2.0, 4.0, 6.7),
                        Rr_factors=(1.0, 1.3), t_level: float = 0.6, ideal_rotor: bool = True, tmp=None) -> dict:
    """Composed ``im_speed_accuracy`` runs over ``speeds_rpm`` x ``Rr_factors``.

    Returns
    -------
    dict
        ``{(Rr_factor, speed_rpm): metrics["speed_accuracy"]}``.
    """
    import tempfile

    from .analysis import analyse
    from .experiment import run_composed
    from . import scenarios

    tmp = Path(tempfile.mkdtemp(prefix="im_speed_accuracy_")) if tmp is None else Path(tmp)
    res = {}
    for rf in Rr_factors:
        for n in speeds_rpm:
            ramp = 0.4 * max(n / 1500.0, 0.1)
            sc = scenarios.make("im_speed_accuracy", speed=n * RPM, loads=[float(T) for T in loads],
                                Rr_factor=float(rf), t_level=t_level, t_start=round(0.1 + ramp + 0.4, 3),
                                ideal_rotor=ideal_rotor)
            bag = tmp / f"im_speed_accuracy-{rf:g}-{n:g}"
            run_composed(sc, bag)
            res[(rf, n)] = analyse(sc, bag)["metrics"]["speed_accuracy"]
    return res


def write_figure(out_dir, res: dict | None = None, slip_md: Path | None = None) -> tuple[Path, Path]:
    """``im_irfoc_speed_accuracy.png`` (speed error against load, tuned o / Rr +30 % x, beside
    the slip-frequency drive's figure ``im_slip_speed_accuracy.png``) and its table ``.md``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = speed_accuracy_grid() if res is None else res
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    speeds = sorted({n for _, n in res})
    rfs = sorted({rf for rf, _ in res})
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for rf, mk in zip(rfs, ("o-", "x--", "s:")):
        for j, n in enumerate(speeds):
            rows = res[(rf, n)]["levels"]
            T = [r["load"] for r in rows]
            ax.plot(T, [r["speed"] / RPM for r in rows], mk, ms=4, color=f"C{j}",
                    label=f"{n:g} r/min" if rf == rfs[0] else None)
            bx.plot(T, [r["error_pct"] for r in rows], mk, ms=4, color=f"C{j}",
                    label=f"{n:g} r/min, {'tuned' if rf == 1.0 else f'Rr x {rf:g}'}")
    ax.set_ylabel("speed [r/min]")
    ax.set_title("speed against load (o tuned, x true Rr 30 % above the model's)", fontsize=9)
    base = next(iter(res.values()))["base_speed"]
    bx.set_ylabel(f"speed error [% of {base / RPM:.0f} r/min]")
    bx.set_title("speed accuracy", fontsize=9)
    for a in (ax, bx):
        a.set_xlabel("load torque [N m]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=6, ncol=2)
    fig.suptitle("sensorless IRFOC with the simulated motor (seed 000), speed accuracy like seed 001 "
                 "Fig. 9-16 (composed rig runs, ideal rotor)", fontsize=10)
    fig.tight_layout()
    png = out_dir / "im_irfoc_speed_accuracy.png"
    fig.savefig(png, dpi=90)
    plt.close(fig)
    loads = [r["load"] for r in next(iter(res.values()))["levels"]]
    lines = [f"Speed error of the sensorless IRFOC [% of {base / RPM:.0f} r/min], steady state under each "
             f"load; tuned / true Rr 30 % above the controller's (ideal rotor: no thermal or deep-bar model).", "",
             "| command [r/min] | " + " | ".join(f"{T:g} N m" for T in loads) + " |",
             "|---|" + "---|" * len(loads)]
    for n in speeds:
        cells = []
        for j in range(len(loads)):
            e = [res[(rf, n)]["levels"][j]["error_pct"] for rf in rfs]
            cells.append(" / ".join(f"{x:+.2f}" for x in e))
        lines.append(f"| {n:g} | " + " | ".join(cells) + " |")
    md = out_dir / "im_irfoc_speed_accuracy.md"
    md.write_text("\n".join(lines) + "\n")
    return png, md


if __name__ == "__main__":   # python -m drive_rig.speed_accuracy [OUT_DIR]
    import sys

    for f in write_figure(sys.argv[1] if len(sys.argv) > 1 else "docs/figures"):
        print(f)
