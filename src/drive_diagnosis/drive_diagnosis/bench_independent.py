"""Benchmark of ``rig diagnose`` on recordings of the independent truth simulator (issue 11).

``rig diagnose-bench --generator independent`` draws cases of :mod:`drive_truthsim` (a
simulator that shares no code with the rig's plants, controllers or this package: its own
integrator, a DSP drive's conventions -- the reference applied 0, 0.5, 1 or 1.5 periods
after its sample, PWM averaging, encoder latency, a filtered-difference speed, ADC noise,
decimated or host-polled logging -- and effect laws of its own), writes each as a contract
CSV + a sidecar written the way a user writes one (nameplate data; no electrical parameters
for a current-controlled drive), diagnoses each with ``rig diagnose`` in its own process
(nothing of the truth can leak: the truth files live in ``truth/`` beside the recordings and
are read only here, after the diagnosis) and scores:

* **exactly right**: the set of named effects is the set hidden (a clean recording: none);
* **false alarms**: clean recordings with any effect named;
* **not analysed**: recordings ``rig diagnose`` refused (status ``not_analysed``, exit 3),
  with the reason;
* **magnitudes**: relative error of each correctly named effect's size (:func:`magnitude_error`);
* **voltage delay**: ``|estimated - true|`` in control periods where voltages were recorded.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np

from .bench import _rig

#: the recovered size of an effect -> (truth key, diagnosis key, how the diagnosis key is
#: turned into the truth's quantity: "abs" as is, "minus_nominal" less the sidecar's value,
#: "ratio_minus_one" over the sidecar's value less 1, "minus_one" less 1)
_MAGNITUDES = {
    "coulomb_friction": ("dT_c", "T_coulomb", "minus_nominal"),
    "viscous_friction": ("dB", "B", "minus_nominal"),
    "inertia_error": ("relative", "J", "ratio_minus_one"),
    "current_sensor_gain": ("gain", "gain", "abs"),
    "current_sensor_offset": ("offset_A", "offset_A", "abs"),
    "dead_time": ("dead_time_s", "dead_time_s", "abs"),
    "cogging": ("amplitude_Nm", "amplitude_Nm", "abs"),
    "flux_harmonics": ("Psi_q6", "Psi_q6", "abs"),
    "thermal_resistance": ("temperature_rise_K", "temperature_rise_K", "abs"),
    "deep_bar": ("share_R", "share_R", "abs"),
}


def magnitude_error(effect: str, truth_eff: dict, found: dict, nominal: dict, machine: str) -> float | None:
    """Relative error of the found size of ``effect`` against the truth simulator's, or None
    where the two do not describe the same quantity (e.g. another saturation law)."""
    if effect == "back_emf_error":
        key = "Ke" if machine == "dc" else "psi_pm"
        f = found.get(key) if key in found else found.get("psi_pm_emf")
        t = truth_eff.get("relative")
        if f is None or t is None or not nominal.get(key):
            return None
        f = f / nominal[key] - 1.0
    elif effect in _MAGNITUDES:
        tk, fk, how = _MAGNITUDES[effect]
        t, f = truth_eff.get(tk), found.get(fk)
        if t is None or f is None:
            return None
        if how == "minus_nominal":
            f = f - float(nominal.get(fk, 0.0) or 0.0)
        elif how == "ratio_minus_one":
            if not nominal.get(fk):
                return None
            f = f / nominal[fk] - 1.0
        if effect == "current_sensor_gain":
            t, f = t - 1.0, f - 1.0
    else:
        return None
    if isinstance(t, (list, tuple)) or isinstance(f, (list, tuple)) or not t:
        return None
    return abs(float(f) - float(t)) / abs(float(t))


def diagnose_one(csv: Path, out_json: Path) -> dict:
    """``rig diagnose CSV --json OUT`` in its own process; the JSON plus exit status and wall."""
    t0 = time.monotonic()
    r = subprocess.run(_rig() + ["diagnose", str(csv), "--json", str(out_json)],
                       capture_output=True, text=True)
    wall = time.monotonic() - t0
    try:
        d = json.loads(out_json.read_text())
    except (OSError, ValueError):
        d = {"status": "failed", "reason": (r.stderr or r.stdout)[-800:]}
    d["_exit"] = r.returncode
    d["_wall_s"] = wall
    if r.returncode not in (0, 3) and d.get("status") != "not_analysed":
        d["status"] = "failed"
        d["reason"] = (r.stderr or r.stdout)[-800:]
    return d


def score_case(truth: dict, d: dict) -> dict:
    """One recording's verdict (module docstring)."""
    hidden = sorted(truth["effect_names"])
    row = {"name": truth["name"], "machine": truth["machine"], "hidden": hidden,
           "status": d.get("status"), "wall_s": round(d.get("_wall_s", float("nan")), 2),
           "columns": truth.get("columns"), "current_controlled": truth.get("current_controlled"),
           "logging": (truth.get("timing", {}).get("logging") or {}).get("mode")}
    if d.get("status") != "analysed":
        row.update(named=None, exact=False, reason=d.get("reason", "")[:300])
        return row
    named = sorted({e["name"] for e in d.get("effects", [])})
    row.update(named=named, exact=named == hidden,
               missed=sorted(set(hidden) - set(named)), spurious=sorted(set(named) - set(hidden)))
    errs = {}
    nominal = truth.get("nominal", {}) or {}
    for e in d.get("effects", []):
        te = next((x for x in truth.get("effects", []) if x["name"] == e["name"]), None)
        if te is not None:
            err = magnitude_error(e["name"], te, e.get("parameters", {}), nominal, truth["machine"])
            if err is not None:
                errs[e["name"]] = round(err, 4)
    row["magnitude_errors"] = errs
    rec = d.get("recording", {}) or {}
    true_d = truth.get("timing", {}).get("voltage_ref_delay")
    if rec.get("voltage_ref_delay") is not None and true_d is not None:
        row["delay_true"] = true_d
        row["delay_found"] = rec["voltage_ref_delay"]
        row["delay_source"] = rec.get("voltage_ref_delay_source")
        row["delay_error"] = round(abs(rec["voltage_ref_delay"] - true_d), 4)
    return row


def summarise(rows: list[dict]) -> dict:
    n = len(rows)
    clean = [r for r in rows if not r["hidden"]]
    analysed = [r for r in rows if r["status"] == "analysed"]
    errs = [v for r in rows for v in (r.get("magnitude_errors") or {}).values()]
    delays = [r for r in rows if "delay_error" in r and r.get("delay_source") == "estimated"]
    by_machine = {}
    for m in sorted({r["machine"] for r in rows}):
        rm = [r for r in rows if r["machine"] == m]
        by_machine[m] = {"n": len(rm), "exact": sum(r["exact"] for r in rm),
                         "clean": sum(not r["hidden"] for r in rm),
                         "false_alarms": sum(bool(r["named"]) for r in rm if not r["hidden"]),
                         "not_analysed": sum(r["status"] != "analysed" for r in rm)}
    return {"n": n, "exact": sum(r["exact"] for r in rows), "exact_fraction": (sum(r["exact"] for r in rows) / n) if n else None,
            "clean": len(clean), "false_alarms": sum(bool(r["named"]) for r in clean),
            "not_analysed": n - len(analysed),
            "magnitude_error_median": float(np.median(errs)) if errs else None,
            "magnitudes_within_15pct": (sum(e <= 0.15 for e in errs), len(errs)),
            "delay_within_quarter_period": (sum(r["delay_error"] <= 0.25 for r in delays), len(delays)),
            "by_machine": by_machine}


def table_md(s: dict, rows: list[dict]) -> str:
    lines = ["| machine | recordings | exactly right | clean | false alarms | not analysed |",
             "|---|---|---|---|---|---|"]
    for m, b in s["by_machine"].items():
        lines.append(f"| {m} | {b['n']} | {b['exact']} | {b['clean']} | {b['false_alarms']} | {b['not_analysed']} |")
    lines.append(f"| **all** | {s['n']} | {s['exact']} ({100 * (s['exact_fraction'] or 0):.0f} %) | {s['clean']} | "
                 f"{s['false_alarms']} | {s['not_analysed']} |")
    w, n = s["magnitudes_within_15pct"]
    dw, dn = s["delay_within_quarter_period"]
    med = s["magnitude_error_median"]
    lines += ["", f"Magnitudes: median error {'n/a' if med is None else f'{100 * med:.0f} %'}, "
                  f"{w}/{n} within 15 %. Voltage delay estimated within 0.25 period: {dw}/{dn}.", "",
              "| recording | hidden | named | delay true -> found | note |", "|---|---|---|---|---|"]
    for r in rows:
        named = "not analysed" if r["named"] is None else (", ".join(r["named"]) or "-")
        dl = f"{r['delay_true']:g} -> {r['delay_found']:.2f}" if "delay_found" in r else ""
        note = r.get("reason", "") if r["named"] is None else ("" if r["exact"] else "wrong")
        lines.append(f"| {r['name']} | {', '.join(r['hidden']) or 'clean'} | {named} | {dl} | {note[:120]} |")
    return "\n".join(lines)


def run_independent_bench(n: int = 12, seed: int = 1, out: str | Path | None = None,
                          machines=("dc", "pmsm", "induction"), progress=print) -> dict:
    """Generate, diagnose and score ``n`` recordings of the independent truth simulator."""
    from drive_truthsim import draw_cases, generate

    out = Path(out or f"bags/diagnose-bench-independent-{seed}")
    rec_dir, res_dir = out / "recordings", out / "results"
    rec_dir.mkdir(parents=True, exist_ok=True)
    res_dir.mkdir(parents=True, exist_ok=True)
    cases = draw_cases(n, seed, machines=tuple(machines))
    rows = []
    t0 = time.monotonic()
    for k, case in enumerate(cases, 1):
        csv = rec_dir / f"{case['name']}.csv"
        if not csv.exists():
            csv = generate(case, rec_dir)
        truth = json.loads((rec_dir / "truth" / f"{case['name']}.json").read_text())
        d = diagnose_one(csv, res_dir / f"{case['name']}.json")
        row = score_case(truth, d)
        rows.append(row)
        el = time.monotonic() - t0
        progress(f"[{k}/{len(cases)}] {case['name']}: hidden {row['hidden'] or 'clean'} -> "
                 f"{'not analysed' if row['named'] is None else (row['named'] or 'nothing')}"
                 f"{'' if row['exact'] else '  (wrong)'}; {el:.0f} s, ~{el / k * (len(cases) - k):.0f} s left")
    s = summarise(rows)
    s["markdown"] = table_md(s, rows)
    (out / "summary.json").write_text(json.dumps({"summary": s, "rows": rows}, indent=1))
    (out / "summary.md").write_text(s["markdown"] + "\n")
    return s
