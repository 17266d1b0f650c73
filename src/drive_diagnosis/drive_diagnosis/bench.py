"""Concealed-effect benchmark: recordings from truth plants with hidden effects, diagnosed blind.

``run_bench(n, seed, out)``:

1. **Generate** (this process): for each case draw a machine (DC ``festo_emms_as_70``, PMSM
   ``grcar_pmac``), a kind (clean 20 %, one effect 65 %, two effects 15 %), the effect types
   and sizes (``EFFECTS``: cogging 0.5-3 % of rated torque, friction 1-5 %, winding
   temperature rise 20-80 K, dead time 0.5-3 us, inertia 10-50 %, the IM's deep-bar share of
   Rr 0.4-1.0, ...), a detuning of the
   nominal model (each of R, L, J, B, Ke = Kt / psi_pm by up to +-3 %), and whether the
   voltages are recorded (85 %; otherwise a current-controlled recording, mechanical effects
   only). The experiment is the rig's registered ``diagnosis_excitation`` scenario
   (:func:`excitation_scenario`; closed-loop speed control with reversals and load steps,
   the controller designed on the *nominal* model), run
   composed with the rig's own plant stages, the truth plant carrying the hidden effect;
   sensor noise and quantisation are the machine file's. The bag's description holds the
   nominal model only; the truth goes to ``truth.json`` outside the bag directory.
2. **Diagnose** each bag with ``rig diagnose`` in a separate process (nothing of the truth
   can leak), and the PySINDy baseline on the same bags (also a separate process, see
   :mod:`drive_diagnosis.baseline`; its threshold set on separate development recordings).
3. **Score**: naming accuracy per effect type, confusion matrix, false alarms on clean
   recordings, relative magnitude errors, held-out rms reduction; a Markdown table.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

DC, PMSM = "festo_emms_as_70", "grcar_pmac"
IM = "aeg_eam90sy4"
MACHINE_FILES = {"dc": DC, "pmsm": PMSM, "induction": IM}

#: effect -> machines it can be hidden in (the rig's plants) and whether it needs voltages
EFFECTS = {
    "dc": ["coulomb_friction", "viscous_friction", "inertia_error", "back_emf_error", "dead_time",
           "current_sensor_offset", "current_sensor_gain", "thermal_resistance"],
    "pmsm": ["cogging", "flux_harmonics", "coulomb_friction", "viscous_friction", "inertia_error",
             "back_emf_error", "dead_time", "current_sensor_offset", "current_sensor_gain",
             "thermal_resistance", "saturation"],
    "induction": ["deep_bar", "thermal_resistance", "coulomb_friction", "viscous_friction", "inertia_error",
                  "dead_time", "current_sensor_offset", "current_sensor_gain"],
}
NEEDS_VOLTAGE = {"dead_time", "thermal_resistance", "current_sensor_gain", "flux_harmonics", "saturation",
                 "deep_bar"}
#: the benchmark recording's length [s]
DURATION = 2.0


def excitation_scenario(kind: str, nominal_overrides: dict, seed: int, duration: float = DURATION):
    """The benchmark's experiment: the rig's ``diagnosis_excitation`` scenario of ``kind`` with
    the nominal model ``nominal_overrides`` (machine-file sections) in every node's config."""
    from drive_rig import scenarios

    return scenarios.make("diagnosis_excitation", kind=kind, duration=float(duration), seed=seed,
                          machine_overrides=json.dumps(nominal_overrides))


def _u(rng, lo, hi):
    return float(rng.uniform(lo, hi))


def _sgn(rng):
    return 1.0 if rng.random() < 0.5 else -1.0


#: effect sizes (ranges of the draw); "hard": the low end, just above the tuning tolerances
SIZES = {
    "normal": {"coulomb": (0.01, 0.05), "viscous_pmsm": (0.01, 0.05), "viscous_dc": (0.1, 0.4),
               "inertia": (0.1, 0.5), "emf": (0.08, 0.2), "dead_time": (0.5e-6, 3e-6),
               "offset": (0.005, 0.03), "gain": (0.01, 0.15), "cogging": (0.005, 0.03),
               "flux6": (0.01, 0.04), "flux12": (0.0, 0.02), "thermal": (20.0, 80.0),
               "saturation": (0.4, 0.7), "deep_bar_R": (0.4, 1.0), "deep_bar_L": (0.35, 0.75)},
    "hard": {"coulomb": (0.005, 0.012), "viscous_pmsm": (0.005, 0.012), "viscous_dc": (0.08, 0.12),
             "inertia": (0.1, 0.15), "emf": (0.06, 0.09), "dead_time": (0.2e-6, 0.5e-6),
             "offset": (0.002, 0.006), "gain": (0.01, 0.02), "cogging": (0.003, 0.006),
             "flux6": (0.004, 0.01), "flux12": (0.0, 0.005), "thermal": (10.0, 25.0),
             "saturation": (0.3, 0.4), "deep_bar_R": (0.2, 0.35), "deep_bar_L": (0.35, 0.75)},
}


def draw_case(rng, idx: int, machines=("dc", "pmsm"), sizes: str = "normal") -> dict:
    """One benchmark case: machine, hidden effects with sizes, detuning, voltages recorded."""
    S = SIZES[sizes]
    from drive_core.machines import load_machine

    kind = machines[int(rng.integers(len(machines)))]
    spec = load_machine(MACHINE_FILES[kind])
    P = spec.parameters
    u = rng.random()
    n_eff = 0 if u < 0.2 else (1 if u < 0.85 else 2)
    voltages = bool(rng.random() < 0.85)
    pool = [e for e in EFFECTS[kind] if voltages or e not in NEEDS_VOLTAGE]
    hidden = [str(x) for x in rng.choice(pool, size=n_eff, replace=False)] if n_eff else []
    # avoid two effects that are one and the same signature in the benchmark's pairs
    if set(hidden) >= {"back_emf_error", "current_sensor_gain"}:
        hidden = hidden[:1]
    detune = {k: 1.0 + _u(rng, -0.03, 0.03) for k in ("R", "L", "J", "B", "K")}
    # a hidden parametric effect is the model's error in that parameter: its own nominal value
    # is the machine file's, so the drawn size is what the model lacks (a detuning of the same
    # parameter could cancel part of it: a hard 8 % viscous error against a -2.3 % detuned B
    # left the model 6 % off, inside the tuning tolerance, and was scored a miss)
    for e, k in (("inertia_error", "J"), ("viscous_friction", "B"), ("back_emf_error", "K")):
        if e in hidden:
            detune[k] = 1.0
    nominal = {"parameters": {}}
    if kind == "dc":
        nominal["parameters"] = {"R": P.R * detune["R"], "L": P.L * detune["L"], "J": P.J * detune["J"],
                                 "B": P.B * detune["B"], "Ke": P.Ke * detune["K"], "Kt": P.Kt * detune["K"]}
    elif kind == "induction":
        nominal["parameters"] = {"Rs": P.Rs * detune["R"], "Rr": P.Rr * detune["K"], "Lls": P.Lls * detune["L"],
                                 "Llr": P.Llr * detune["L"], "Lm": P.Lm * (2.0 - detune["K"]),
                                 "J": P.J * detune["J"], "B": P.B * detune["B"]}
    else:
        nominal["parameters"] = {"R": P.R * detune["R"], "Ld": P.Ld * detune["L"], "Lq": P.Lq * detune["L"],
                                 "J": P.J * detune["J"], "psi_pm": P.psi_pm * detune["K"]}
    truth = {"parameters": {}, "converter": {}, "sensors": {}}
    extras = {}
    sizes = {}
    Tr = spec.rated.T
    Ir = spec.rated.I or spec.rated.I_peak
    for e in hidden:
        if e == "coulomb_friction":
            f = _u(rng, *S["coulomb"])
            truth["parameters"]["T_coulomb"] = P.T_coulomb + f * Tr
            if kind == "dc":
                truth["parameters"]["T_static"] = (P.T_coulomb + f * Tr) * 1.2
            elif kind == "induction":
                truth["parameters"]["T_static"] = max(P.T_static, (P.T_coulomb + f * Tr) * 1.2)
            sizes[e] = {"dT_c": f * Tr, "relative_to_rated": f}
        elif e == "viscous_friction":
            f = _u(rng, *S["viscous_pmsm"])
            if kind == "dc":
                # the DC machine's B already carries 40 % of rated torque at 200 rad/s: its error
                # is sized against B (10-40 %), not against rated torque
                f = _u(rng, *S["viscous_dc"])
                dB = f * P.B * _sgn(rng)
            else:
                dB = f * Tr / (50.0 if kind == "induction" else 35.0)
            truth["parameters"]["B"] = max(P.B + dB, 0.0)
            sizes[e] = {"dB": truth["parameters"]["B"] - P.B, "relative_to_rated": f}
        elif e == "inertia_error":
            f = _u(rng, *S["inertia"]) * _sgn(rng)
            truth["parameters"]["J"] = P.J * (1 + f)
            sizes[e] = {"relative": f}
        elif e == "back_emf_error":
            f = _u(rng, *S["emf"]) * _sgn(rng)
            if kind == "dc":
                truth["parameters"].update(Ke=P.Ke * (1 + f), Kt=P.Kt * (1 + f))
            else:
                truth["parameters"]["psi_pm"] = P.psi_pm * (1 + f)
            sizes[e] = {"relative": f}
        elif e == "dead_time":
            td = _u(rng, *S["dead_time"])
            truth["converter"]["dead_time"] = td
            sizes[e] = {"dead_time_s": td}
        elif e == "current_sensor_offset":
            f = _u(rng, *S["offset"]) * _sgn(rng)
            truth["sensors"]["current_offset"] = f * Ir
            sizes[e] = {"offset_A": f * Ir}
        elif e == "current_sensor_gain":
            f = _u(rng, *S["gain"]) * _sgn(rng)
            truth["sensors"]["current_gain"] = 1 + f
            sizes[e] = {"gain": 1 + f}
        elif e == "cogging":
            f = _u(rng, *S["cogging"])
            ph = _u(rng, 0, 2 * math.pi)
            extras["cogging"] = {"a1": f * Tr * math.cos(ph), "b1": f * Tr * math.sin(ph)}
            sizes[e] = {"amplitude_Nm": f * Tr, "order": 24}
        elif e == "flux_harmonics":
            f6 = _u(rng, *S["flux6"]) * _sgn(rng)
            f12 = _u(rng, *S["flux12"]) * _sgn(rng)
            extras["flux_emf"] = {"Psi_q6": f6 * P.psi_pm, "Psi_q12": f12 * P.psi_pm}
            sizes[e] = {"Psi_q6": f6 * P.psi_pm, "Psi_q12": f12 * P.psi_pm}
        elif e == "thermal_resistance":
            dT = _u(rng, *S["thermal"])
            sizes[e] = {"temperature_rise_K_target": dT}
            extras["thermal_target_K"] = dT
        elif e == "deep_bar":
            # the IM plant's deep-bar rotor (its bar ladder) switched on in the truth plant
            # with drawn bar shares of Rr and Llr (the plant stage's deep_bar_params,
            # DeepBarRotorParams; the plant's default 0.75, 0.55); its visibility is the
            # excitation's slip frequency
            sizes[e] = {"share_R": _u(rng, *S["deep_bar_R"]), "share_L": _u(rng, *S["deep_bar_L"])}
        elif e == "saturation":
            # the incremental q inductance falls by d at the rated current (atan flux map of
            # drive_core.pmsm_params.SaturationParams): (I_r / i_sat)^2 = d / (1 - d)
            d = _u(rng, *S["saturation"])
            i_sat = Ir / math.sqrt(d / (1.0 - d))
            extras["saturation"] = {"i_sat_q": i_sat}
            sizes[e] = {"i_sat_q_A": i_sat, "Lq_inc_drop_at_rated": d,
                        "k_sat_per_A2": 1.0 / (3.0 * i_sat ** 2)}
    return {"index": idx, "kind": kind, "machine": MACHINE_FILES[kind], "hidden": hidden,
            "sizes": sizes, "nominal_overrides": nominal, "truth_overrides": truth, "extras": extras,
            "voltages": voltages, "seed": int(rng.integers(0, 2 ** 31 - 1))}


#: the PMSM benchmark excitation's mean stator copper loss at the cold resistance,
#: 1.5 R |i|^2 [W] (measured: fitted to the end rises of seven thermal cases of earlier
#: runs, each within 0.8 %; the stator's iron-loss share came out negligible)
PMSM_COPPER_LOSS = 9.6
#: the truth stator node's conductance to ambient [W/K] (the rotor's is off)
PMSM_G_SA = 0.01


def pmsm_stator_capacity(dT: float, duration: float = DURATION) -> float:
    """The PMSM truth stator heat capacity ``C_s`` [J/K] that the benchmark excitation heats
    by ``dT`` [K] over ``duration`` [s].

    The stator node (drive_core.pmsm_params.PMSMThermalParams, ``G_sr = 0``) with the copper
    loss growing with the resistance ``R_ref (1 + alpha_cu theta)`` at the mean loss
    :data:`PMSM_COPPER_LOSS` ``P``: ``C_s dtheta/dt = P + b theta``, ``b = alpha_cu P - G_sa``,
    ``theta(D) = P/b (exp(b D/C_s) - 1)``, so ``C_s = b D / ln(1 + b dT / P)``."""
    from drive_core.pmsm_params import PMSMThermalParams
    b = PMSMThermalParams().alpha_cu * PMSM_COPPER_LOSS - PMSM_G_SA
    return b * duration / math.log1p(b * dT / PMSM_COPPER_LOSS)


def truth_extras(case: dict, duration: float = DURATION) -> dict:
    """The PMSM truth plant's ``extras`` sections (the plant stage's public parameter,
    overlaid on the scenario's switched-off harmonics and cogging): the hidden cogging, flux
    harmonics, saturation, and for a winding temperature rise a small stator heat capacity
    (:func:`pmsm_stator_capacity`; the exact rise is read from the plant at the end)."""
    ex = {k: dict(case["extras"][k]) for k in ("cogging", "flux_emf", "saturation") if k in case["extras"]}
    if "thermal_target_K" in case["extras"]:
        ex["thermal"] = {"C_s": pmsm_stator_capacity(case["extras"]["thermal_target_K"], duration),
                         "G_sa": PMSM_G_SA, "G_sr": 0.0}
    return ex


#: the DC benchmark excitation's mean copper loss R <i_a^2> [W] (measured: 11.9-13.0 W, i_a 1.35 A rms)
DC_MEAN_LOSS = 12.5
#: the DC truth winding: heat capacity of the copper [J/K] (about 1.5 kg) and its thermal time
#: constant in multiples of the (accelerated) run it stands for
DC_WINDING_C, DC_TAU_RUNS = 600.0, 5.0


def truth_dc_thermal(case: dict, duration: float = DURATION) -> tuple[dict, float]:
    """The DC truth plant's winding thermal network for a hidden winding temperature rise:
    machine parameters ``C_w``, ``G_wa`` and the plant stage's ``thermal_speedup``.

    The recording stands for ``speedup x duration`` of operation of a winding of heat capacity
    :data:`DC_WINDING_C` whose thermal time constant ``C_w/G_wa`` is :data:`DC_TAU_RUNS` times
    that, the speedup chosen so the benchmark's mean copper loss heats it by about the target
    over the run (the exact rise is read from the plant at the end).
    """
    dT = case["extras"]["thermal_target_K"]
    speedup = max(1.0, DC_WINDING_C * dT / (DC_MEAN_LOSS * duration))
    G = DC_WINDING_C / (DC_TAU_RUNS * speedup * duration)
    return {"C_w": DC_WINDING_C, "G_wa": G}, speedup


#: the stator heating power per degree of the IM excitation [W] that brings the stator
#: rise to about the target with C_s = IM_MEAN_LOSS duration / target (measured: the stator
#: loss of ~100 W plus what the hotter rotor gives it; rises 1.65-2.1 x the target at 100 W)
IM_MEAN_LOSS = 200.0


def truth_im_plant(case: dict, duration: float = DURATION) -> dict:
    """The IM truth plant's public parameters for the hidden effects: ``deep_bar`` on with the
    drawn bar shares (``deep_bar_params``), and for
    a winding temperature rise the thermal network on with heat capacities (``thermal_params``
    ``C_s``, ``C_r``) small enough that the excitation's losses heat the stator by about the
    target over the run (the rotor, with a quarter of the capacity and its own loss, by a
    similar amount; the exact rises are read from the plant at the end), stepped every 10 ms."""
    cfg = {"deep_bar": "deep_bar" in case["hidden"]}
    if cfg["deep_bar"] and "share_R" in case["sizes"].get("deep_bar", {}):
        d = case["sizes"]["deep_bar"]
        cfg["deep_bar_params"] = json.dumps({"share_R": d["share_R"], "share_L": d["share_L"]})
    if "thermal_target_K" in case["extras"]:
        C_s = IM_MEAN_LOSS * duration / case["extras"]["thermal_target_K"]
        cfg.update(thermal=True, thermal_period=0.01,
                   thermal_params=json.dumps({"C_s": C_s, "C_r": 0.4 * C_s}))
    return cfg


def generate(case: dict, out: Path, duration: float = DURATION) -> Path:
    """Run the case's experiment composed with the truth plant; write the bag (nominal description).

    Two scenarios of the same experiment: the *nominal* one (every node configured with the
    detuned nominal model) is what the bag describes; the *truth* one differs only in the
    plant node, configured through the plant stage's public parameters: ``machine_overrides``
    = the machine file + the hidden contract parameters, and for a PMSM ``extras`` = the
    hidden sized effects (:func:`truth_extras`). The run uses the truth scenario's stages.
    """
    import dataclasses

    from drive_rig.bagio import BagWriter
    from drive_rig.composed import ComposedRun
    from drive_rig.scenarios import NodeSpec

    kind = case["kind"]
    sc = excitation_scenario(kind, case["nominal_overrides"], case["seed"], duration)
    # truth = the machine file + the hidden effect (the nominal detuning is the model's error)
    tr = {k: dict(v) for k, v in case["truth_overrides"].items() if v}
    plant_ns = sc.nodes["plant"]
    speedup = None
    if kind == "dc" and "thermal_target_K" in case["extras"]:
        winding, speedup = truth_dc_thermal(case, duration)
        tr.setdefault("parameters", {}).update(winding)
    cfg = dict(plant_ns.config, machine_overrides=json.dumps(tr) if tr else "")
    if speedup is not None:
        cfg["thermal_speedup"] = speedup
    if kind == "pmsm":
        cfg["extras"] = json.dumps(truth_extras(case, duration))
    if kind == "induction":
        cfg.update(truth_im_plant(case, duration))
    truth_sc = dataclasses.replace(sc, nodes=dict(sc.nodes, plant=NodeSpec(
        plant_ns.package, plant_ns.executable, plant_ns.stage, config=cfg)))
    stages = truth_sc.stages()
    plant_stage = next(s for s in stages if s.master)
    extras = getattr(plant_stage, "extras", None)
    bag = out / f"case{case['index']:03d}"
    drop = set() if case["voltages"] else {"phase_voltages", "voltage_command"}
    drop |= {"temperature_stator", "temperature_rotor"}   # no winding sensors on the benchmark rig
    with BagWriter(bag, description=sc.describe()) as w:
        def sink(key, t_ns, values):
            if key not in drop:
                w.write(key, t_ns, values)
        ComposedRun(stages).run(sc.duration, sink=sink)
    if kind == "pmsm":
        m = plant_stage.plant.motor
        case["truth_end"] = {"T_s": m.T_s, "T_r": m.T_r}
        if "thermal_resistance" in case["hidden"]:
            case["sizes"]["thermal_resistance"]["temperature_rise_K"] = m.T_s - extras.thermal.T_amb
    elif kind == "induction":
        pl = plant_stage.plant
        case["truth_end"] = {"T_s": pl.T_stator, "T_r": pl.T_rotor}
        if "thermal_resistance" in case["hidden"]:
            case["sizes"]["thermal_resistance"].update(temperature_rise_K=pl.T_stator - pl.ambient,
                                                      rotor_temperature_rise_K=pl.T_rotor - pl.ambient)
    elif "thermal_resistance" in case["hidden"]:
        rise = plant_stage.plant.winding_temperature_rise
        case["truth_end"] = {"theta_w": rise}
        case["sizes"]["thermal_resistance"].update(temperature_rise_K=rise, thermal_speedup=speedup)
    return bag


# ------------------------------------------------------------------------- scoring
MAGNITUDE_KEYS = {
    "coulomb_friction": ("dT_c", "dT_c"), "viscous_friction": ("dB", "dB"),
    "inertia_error": ("relative", "relative"), "dead_time": ("dead_time_s", "dead_time_s"),
    "current_sensor_offset": ("offset_A", "offset_A"), "current_sensor_gain": ("gain", "gain"),
    "cogging": ("amplitude_Nm", "amplitude_Nm"), "flux_harmonics": ("Psi_q6", "Psi_q6"),
    "thermal_resistance": ("temperature_rise_K", "temperature_rise_K"),
    "saturation": ("i_sat_q_A", "i_sat_q_A"), "deep_bar": ("share_R", "share_R"),
}


def magnitude_error(effect: str, truth: dict, found: dict, kind: str) -> float | None:
    """Relative error of the recovered size of ``effect`` against the truth (deviations from
    the machine file, so the nominal model's detuning does not count as an error)."""
    from drive_core.machines import load_machine
    P = load_machine(MACHINE_FILES[kind]).parameters
    t = f = None
    if effect == "back_emf_error":
        t = truth.get("relative")
        K = found.get("Ke") if kind == "dc" else (found.get("psi_pm") or found.get("psi_pm_emf"))
        f = None if K is None else K / (P.Ke if kind == "dc" else P.psi_pm) - 1.0
    elif effect == "inertia_error":
        t = truth.get("relative")
        f = None if found.get("J") is None else found["J"] / P.J - 1.0
    elif effect == "viscous_friction":
        t = truth.get("dB")
        f = None if found.get("B") is None else found["B"] - P.B
    elif effect == "coulomb_friction":
        t = truth.get("dT_c")
        f = None if found.get("T_coulomb") is None else found["T_coulomb"] - P.T_coulomb
    elif effect == "current_sensor_gain":
        t = None if truth.get("gain") is None else truth["gain"] - 1.0
        f = None if found.get("gain") is None else found["gain"] - 1.0
    else:
        k = {"dead_time": "dead_time_s", "current_sensor_offset": "offset_A", "cogging": "amplitude_Nm",
             "flux_harmonics": "Psi_q6", "thermal_resistance": "temperature_rise_K",
             "saturation": "i_sat_q_A", "deep_bar": "share_R"}.get(effect)
        if k:
            t, f = truth.get(k), found.get(k)
    if t is None or f is None or not t:
        return None
    return abs(f - t) / abs(t)


#: the held-out reductions the bench reports (rms ratio, best signal): ``nominal`` the
#: contract's before -> after (the nominal model -> the updated model) in the fit's band;
#: ``wideband`` the same unfiltered (floored by the sensor noise and the encoder count);
#: ``effects`` the named effects alone (the updated model without them, refitted -> the
#: updated model) in band: the refinement of a few-% detuned nominal model alone reduces a
#: clean recording's residual many times, this one is 1 on a clean recording
REDUCTIONS = {"nominal": ("before", "rms"), "wideband": ("before", "rms_wideband"),
              "effects": ("refined_nominal", "rms")}


def held_out_reduction(fit: dict, ref: str = "refined_nominal", key: str = "rms") -> float | None:
    """Largest per-signal ratio of the ``ref`` model's held-out rms to the updated model's."""
    b, a = fit.get(ref) or {}, fit.get("after") or {}
    rs = [b[s][key] / a[s][key] for s in b if s in a and key in b[s] and key in a[s] and a[s][key] > 0]
    return max(rs) if rs else None


def score(cases: list, key: str = "diagnosis") -> dict:
    """Naming accuracy, confusion, false alarms, magnitude errors, held-out reduction."""
    per = {}
    conf: dict = {}
    clean_total = clean_alarm = 0
    exact = 0
    mags: dict = {}
    reductions: dict = {}
    for c in cases:
        d = c.get(key) or {}
        names = sorted({e["name"] for e in d.get("effects", [])})
        truth = sorted(c["hidden"])
        if names == truth:
            exact += 1
        if not truth:
            clean_total += 1
            clean_alarm += bool(names)
            for n in names:
                conf.setdefault("none", {}).setdefault(n, 0)
                conf["none"][n] += 1
            if not names:
                conf.setdefault("none", {}).setdefault("none", 0)
                conf["none"]["none"] += 1
        for t in truth:
            p = per.setdefault(t, {"n": 0, "found": 0})
            p["n"] += 1
            ok = t in names
            p["found"] += ok
            row = conf.setdefault(t, {})
            if ok:
                row[t] = row.get(t, 0) + 1
            others = [n for n in names if n not in truth]
            if not ok:
                lab = others[0] if others else "none"
                row[lab] = row.get(lab, 0) + 1
            if ok:
                fe = next(e for e in d["effects"] if e["name"] == t)
                err = magnitude_error(t, c["sizes"].get(t, {}), fe.get("parameters", {}), c["kind"])
                if err is not None:
                    mags.setdefault(t, []).append(err)
        if truth and d.get("fit"):
            for kind_r, (ref, key_rms) in REDUCTIONS.items():
                r = held_out_reduction(d["fit"], ref, key_rms)
                if r is not None:
                    reductions.setdefault(kind_r, []).append(r)
    return {"cases": len(cases), "exact": exact, "per_effect": per, "confusion": conf,
            "clean": clean_total, "false_alarms": clean_alarm,
            "magnitude_error_median": {k: float(np.median(v)) for k, v in mags.items()},
            "magnitude_within_15pct": {k: float(np.mean(np.array(v) < 0.15)) for k, v in mags.items()},
            **{f"held_out_reduction{sfx}_{stat}": (float(f(np.array(reductions[kr]))) if reductions.get(kr) else None)
               for kr, sfx in (("nominal", ""), ("wideband", "_wideband"), ("effects", "_effects_alone"))
               for stat, f in (("median", np.median), ("ge3", lambda v: np.mean(v >= 3)))}}


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.1f}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def table_md(s_proj: dict, s_base: dict | None) -> str:
    lines = ["| effect | cases | rig diagnose | PySINDy baseline | magnitude error (median) | within 15 % |",
             "|---|---|---|---|---|---|"]
    keys = sorted(set(s_proj["per_effect"]) | set((s_base or {}).get("per_effect", {})))
    for k in keys:
        p = s_proj["per_effect"].get(k, {"n": 0, "found": 0})
        b = (s_base or {}).get("per_effect", {}).get(k, {"n": 0, "found": 0})
        me = s_proj["magnitude_error_median"].get(k)
        w = s_proj["magnitude_within_15pct"].get(k)
        lines.append(f"| {k} | {p['n']} | {p['found']}/{p['n']} | {b['found']}/{b['n']} | "
                     f"{'' if me is None else f'{100 * me:.1f} %'} | {'' if w is None else f'{100 * w:.0f} %'} |")
    fa_p = f"{s_proj['false_alarms']}/{s_proj['clean']}"
    fa_b = f"{s_base['false_alarms']}/{s_base['clean']}" if s_base else "-"
    lines.append(f"| clean (false alarms) | {s_proj['clean']} | {fa_p} | {fa_b} | | |")
    lines.append(f"| all exactly right | {s_proj['cases']} | {s_proj['exact']}/{s_proj['cases']} | "
                 f"{s_base['exact'] if s_base else '-'}/{s_proj['cases']} | | |")
    return "\n".join(lines)


def confusion_md(s: dict) -> str:
    labels = sorted({k for row in s["confusion"].values() for k in row} | set(s["confusion"]))
    lines = ["| truth \\ named | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for t in sorted(s["confusion"]):
        row = s["confusion"][t]
        lines.append(f"| {t} | " + " | ".join(str(row.get(l, "")) for l in labels) + " |")
    return "\n".join(lines)


def _rig() -> list[str]:
    exe = Path(sys.executable).with_name("rig")
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-m", "drive_rig.cli"]


def run_bench(n: int = 10, seed: int = 1, out: str | Path | None = None, machines=("dc", "pmsm"),
              baseline: bool = True, dev: int = 8, progress=print, sizes: str = "normal",
              effect: str | None = None, rerun: bool = False) -> dict:
    """Generate ``n`` cases, diagnose each in a separate process, score; returns the summary.

    ``rerun``: diagnose with ``rig diagnose --rerun`` (the experiment re-run with the nominal
    and the updated model, :mod:`drive_diagnosis.reproduce`) and record each case's
    reproduction ratios (``reproduction`` per case, medians in ``reproduction``).

    ``effect``: keep only drawn cases that hide this effect (the benchmark's draw conditioned
    on it, alone or with a second effect); the baseline's development cases stay unconditioned.
    """
    from .reproduce import ratios as _reproduction_ratios
    if effect is not None:
        known = sorted({e for m in machines for e in EFFECTS.get(m, [])})
        if effect not in known:
            from drive_core.errors import RigError
            raise RigError(f"diagnose-bench --effect: {effect!r} is not hidden on {', '.join(machines)}; "
                           f"known: {', '.join(known)}")
    out = Path(out) if out else Path("bags") / f"diagnose-bench-{seed}"
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    truth_dir = out / "truth"
    truth_dir.mkdir(exist_ok=True)
    cases = []
    while len(cases) < n:
        c = draw_case(rng, len(cases), machines, sizes)
        if effect is None or effect in c["hidden"]:
            cases.append(c)
    dev_rng = np.random.default_rng(seed + 10_000)
    dev_cases = [draw_case(dev_rng, 1000 + i, machines, sizes) for i in range(dev)] if baseline else []
    t0 = time.monotonic()
    for c in cases + dev_cases:
        c["bag"] = str(generate(c, out / ("dev" if c["index"] >= 1000 else "cases")))
        (truth_dir / f"case{c['index']:04d}.json").write_text(json.dumps(c, indent=1, default=float))
        progress(f"generated case {c['index']}: {c['kind']} hidden={c['hidden']} voltages={c['voltages']}")
    t_gen = time.monotonic() - t0
    walls = []
    for c in cases:
        js = out / "diagnoses" / f"case{c['index']:03d}.json"
        js.parent.mkdir(exist_ok=True)
        t1 = time.monotonic()
        js.unlink(missing_ok=True)
        r = subprocess.run(_rig() + ["diagnose", c["bag"], "--json", str(js)] + (["--rerun"] if rerun else []),
                           capture_output=True, text=True)
        walls.append(time.monotonic() - t1)
        # with --rerun, exit 2 and a JSON: diagnosed, the re-run refused (in the JSON's reproduction)
        ok = r.returncode == 0 or (rerun and r.returncode == 2)
        c["diagnosis"] = json.loads(js.read_text()) if ok and js.exists() else \
            {"effects": [], "error": r.stderr.strip()[-500:]}
        names = [e["name"] for e in c["diagnosis"].get("effects", [])]
        progress(f"case {c['index']}: hidden {c['hidden']} -> named {names} ({walls[-1]:.1f} s)")
    s_proj = score(cases)
    s_base = None
    if baseline:
        from .baseline import run_baseline_subprocess
        th = run_baseline_subprocess([c["bag"] for c in dev_cases], [c["hidden"] for c in dev_cases], out)
        res = run_baseline_subprocess([c["bag"] for c in cases], None, out, threshold=th)
        for c, b in zip(cases, res):
            c["baseline"] = b
        s_base = score(cases, "baseline")
        s_base["threshold"] = th
    summary = {"n": n, "seed": seed, "sizes": sizes, "generation_s": t_gen, "diagnose_wall_s_median": float(np.median(walls)),
               "project": s_proj, "baseline": s_base,
               "cases": [{k: c.get(k) for k in ("index", "kind", "hidden", "voltages", "sizes")} |
                         {"named": [e["name"] for e in c["diagnosis"].get("effects", [])],
                          "baseline": [e["name"] for e in (c.get("baseline") or {}).get("effects", [])]}
                         | ({"reproduction": _reproduction_ratios(c["diagnosis"])} if rerun else {})
                         for c in cases]}
    if rerun:
        rr = {k: [x["reproduction"][k] for x in summary["cases"]
                  if (x["reproduction"] or {}).get(k) is not None] for k in ("torque_current", "theta_m")}
        summary["reproduction"] = {f"{k}_ratio_median": float(np.median(v)) if v else None for k, v in rr.items()}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    md = [f"# rig diagnose-bench --n {n} --seed {seed} --sizes {sizes}"
          + (f" --effect {effect}" if effect else ""), "",
          table_md(s_proj, s_base), "", "Confusion matrix (rig diagnose):", "", confusion_md(s_proj), "",
          "Held-out prediction-error rms reduction where an effect was present (best signal): "
          + "; ".join(f"{label}: median {_fmt(s_proj[f'held_out_reduction{sfx}_median'])} x, "
                      f">= 3 x in {_pct(s_proj[f'held_out_reduction{sfx}_ge3'])}"
                      for sfx, label in (("", "nominal -> updated model, in the fit's band"),
                                         ("_wideband", "the same unfiltered"),
                                         ("_effects_alone", "the named effects alone (updated model without "
                                                            "them -> updated), in band"))),
          f"Wall time per diagnosis (2 s recording, separate process): median {np.median(walls):.1f} s", ""]
    if rerun:
        md[-1:-1] = [f"Re-run of each experiment (rig diagnose --rerun), rms to the recording nominal / updated "
                     f"model, median: torque current x{_fmt(summary['reproduction']['torque_current_ratio_median'])}, "
                     f"angle x{_fmt(summary['reproduction']['theta_m_ratio_median'])}"]
    md.append("| case | machine | voltages | hidden | rig diagnose | PySINDy |")
    md.append("|---|---|---|---|---|---|")
    for c in summary["cases"]:
        md.append(f"| {c['index']} | {c['kind']} | {'yes' if c['voltages'] else 'no'} | "
                  f"{', '.join(c['hidden']) or '-'} | {', '.join(c['named']) or '-'} | {', '.join(c['baseline']) or '-'} |")
    (out / "summary.md").write_text("\n".join(md) + "\n")
    summary["markdown"] = "\n".join(md)
    return summary


def timing_bench(out: str | Path, duration: float = 20.0, progress=print) -> dict:
    """Wall time of ``rig diagnose`` (separate process) on a ``duration`` s recording at the
    rig's control rate (10 kHz; the IM rig's 5 kHz), one DC, one PMSM and one IM, each with
    one hidden effect."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = {}
    for kind, machine, truth, hidden in (
            ("dc", DC, {"parameters": {"T_coulomb": 0.16, "T_static": 0.19}}, ["coulomb_friction"]),
            ("pmsm", PMSM, {}, ["cogging"]),
            ("induction", IM, {}, ["deep_bar"])):
        case = {"index": 900 + len(res), "kind": kind, "machine": machine, "hidden": hidden, "sizes": {},
                "nominal_overrides": {"parameters": {}}, "truth_overrides": truth,
                "extras": {"cogging": {"a1": 0.1, "b1": 0.05}} if kind == "pmsm" else {},
                "voltages": True, "seed": 3}
        t0 = time.monotonic()
        bag = generate(case, out, duration)
        t_gen = time.monotonic() - t0
        js = out / f"timing_{kind}.json"
        t1 = time.monotonic()
        r = subprocess.run(_rig() + ["diagnose", str(bag), "--json", str(js)], capture_output=True, text=True)
        wall = time.monotonic() - t1
        named = [e["name"] for e in json.loads(js.read_text())["effects"]] if r.returncode == 0 else r.stderr[-300:]
        res[kind] = {"duration_s": duration, "generate_s": t_gen, "diagnose_wall_s": wall, "named": named}
        progress(f"{kind}: {duration:g} s recording diagnosed in {wall:.1f} s wall (named {named})")
    (out / "timing.json").write_text(json.dumps(res, indent=1))
    return res
