"""``diagnose``: recording + nominal model -> named missing effects, updated model, evidence.

Steps (docs/diagnosis.md): read and validate the recording (:mod:`.signals`); choose the
comparison path from what it carries (electrical + mechanical with voltages, mechanical
only without); build the nominal model's residual equations (:mod:`.equations`; the
induction machine's with its reconstructed rotor flux, :mod:`.im_equations`); locate the
residual (:mod:`.locate`); fit every candidate of the effect library (:mod:`.effects`) and
select by held-out improvement with a parameter penalty (:mod:`.fit`); report per-signal
prediction errors before/after by multiple shooting on the held-out blocks
(:mod:`.shooting`); write the diagnosis JSON (contract "Diagnosis output"), the updated
machine file and, on request, a Markdown report with figures (:mod:`.report`).
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import effects as fx
from .equations import build
from .fit import Selector, drop_one_improvement
from .locate import findings
from .shooting import residual_table
from .signals import load_recording, nominal_model, prepare


@dataclass
class Diagnosis:
    """Result of :func:`diagnose` (``as_json()`` is the contract's document)."""

    machine: str
    path: str
    effects: list
    refinements: list
    fit_before: dict
    fit_after: dict
    fit_refined: dict
    findings: list
    candidates: list
    notes: list
    updated_model: dict
    updated_extras: dict | None
    wall_time: float = 0.0
    #: the timing and conventions used or estimated (contract: ``recording``)
    recording: dict = field(default_factory=dict)
    context: object = None
    extra: dict = field(default_factory=dict)
    #: the re-run of the recorded experiment (``diagnose(..., rerun=True)``): a
    #: :class:`drive_diagnosis.reproduce.Reproduction`, or ``{"refused": why}``
    reproduction: object = None

    def as_json(self) -> dict:
        out = self._as_json()
        if self.reproduction is not None:
            r = self.reproduction
            out["reproduction"] = r if isinstance(r, dict) else r.as_json()
        return out

    def _as_json(self) -> dict:
        return {"status": "analysed",
                "machine": self.machine,
                "recording": self.recording,
                "effects": self.effects,
                "fit": {"before": self.fit_before, "after": self.fit_after, "held_out": True,
                        "refined_nominal": self.fit_refined,
                        "band": "rms/nrmse: prediction error in the fit's band (the equation's "
                                "state-variable filter, band_Hz); *_wideband: unfiltered"},
                "path": self.path,
                "refinements": self.refinements,
                "findings": [f["text"] for f in self.findings],
                "candidates": self.candidates,
                "notes": self.notes,
                "wall_time_s": round(self.wall_time, 3)}


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _evidence(eff, found: list, th, sd, words: str) -> str:
    rel = {"cogging": ("order",), "flux_harmonics": ("order",), "coulomb_friction": ("speed_sign",),
           "dead_time": ("current_sign",), "inertia_error": ("acceleration",),
           "thermal_resistance": ("drift",), "current_sensor_offset": ("offset",),
           "viscous_friction": ("speed_region",), "back_emf_error": ("speed_region", "level"),
           "current_sensor_gain": ("level",), "saturation": ("speed_region", "level"),
           "deep_bar": ("slip",)}.get(eff.name, ())
    texts = [f["text"] for f in found if f["kind"] in rel]
    if eff.name in ("cogging",):
        texts = [f["text"] for f in found if f["kind"] == "order" and f["equation"] == "M"][:1] or texts
    if eff.name == "flux_harmonics":
        texts = [f["text"] for f in found if f["kind"] == "order" and f["equation"] != "M"][:1] or texts[:1]
    base = f"{eff.signature}; fitted {words}"
    return base + (("; " + texts[0]) if texts else "")


def diagnose(recording, model: str | Path | None = None, report_dir: str | Path | None = None,
             json_out: str | Path | None = None, model_out: str | Path | None = None,
             rerun: bool = False) -> Diagnosis:
    """Diagnose ``recording`` (bag dir, .mcap or .csv) against its nominal model.

    Parameters
    ----------
    recording : str or Path
    model : str or Path, optional
        Machine YAML of the nominal model (default: the recording's description/sidecar). A
        ``<stem>.extras.yaml`` beside it carries PMSM flux harmonics/cogging/thermal data.
    report_dir : str or Path, optional
        Write ``report.md`` and PNG figures there.
    json_out : str or Path, optional
        Write the diagnosis JSON there (and the updated model as ``<json stem>.model.yaml``
        unless ``model_out`` is given).
    rerun : bool
        Also re-run the recorded experiment with the nominal and the updated model and compare
        both with the recording (:func:`drive_diagnosis.reproduce.reproduce`; bags and figure
        in ``report_dir``/``rerun`` or ``<json stem>.rerun/``); a recording that names no rig
        scenario gets ``reproduction = {"refused": why}``, the diagnosis itself stands.

    Raises
    ------
    RigError
        Unreadable recording, missing/invalid signals, no nominal model.
    """
    t0 = time.monotonic()
    rec = load_recording(recording)
    nom = nominal_model(rec, model)
    sig = prepare(rec, nom)
    ctx = build(sig, nom)
    notes = list(sig.notes)
    path = ("electrical + mechanical" if sig.has_voltage else "mechanical only") + \
        (f" (voltages: {sig.v_source})" if sig.has_voltage else "")
    if sig.v_source == "applied":
        notes.append("only applied voltages recorded: converter effects (dead time) are inside the "
                     "measurement and cannot be seen")
    notes.append(f"nominal model: {nom.spec.name or nom.spec.machine} from {nom.source}")
    is_im = sig.machine == "induction"
    if is_im:
        im = ctx.a["im"]
        notes.append(f"induction machine: rotor flux reconstructed by the current model (nominal rotor "
                     f"equation driven by the measured current and speed); resistances at the "
                     f"{im.temperatures} temperatures; nominal deep bar "
                     f"{'on' if im.nom.deep_bar else 'off'}, thermal network {'on' if im.nom.thermal else 'off'}")
    if not is_im and nom.extras is not None and nom.extras.saturation.active:
        notes.append("the nominal model's saturation (extras.saturation) is not in the residual "
                     "equations, which use the unsaturated inductances: a saturation found is the "
                     "whole of it, not a correction")
    sel = Selector(ctx)
    cands = fx.candidates(ctx)
    log: list[str] = []
    final, held_fit, chosen, table = sel.select(cands, log)
    if is_im:
        # the rotor-side effects' sizes: one Gauss-Newton pass about the fitted model
        from .im_effects import relinearise
        final.theta, final.sd = relinearise(sel, final, ctx)
    notes += log
    base_fit = sel.fit(sel.base)
    found = findings(ctx, base_fit.resid)
    # classify chosen designs into named effects and refinements
    spec_map = nom.spec.to_mapping()
    upd = copy.deepcopy(spec_map)
    upd.setdefault("converter", {})
    upd.setdefault("sensors", {})
    if is_im:
        upd["extras"] = nom.extras.to_mapping()
    elif nom.extras is not None:
        emf = nom.extras.flux.emf_coefficients(nom.spec.parameters.psi_pm)
        upd["extras"] = {"flux_emf": {"Psi_d6": emf.Psi_d6, "Psi_d12": emf.Psi_d12,
                                      "Psi_q6": emf.Psi_q6, "Psi_q12": emf.Psi_q12},
                         "cogging": nom.extras.cogging.to_mapping(),
                         "thermal": nom.extras.thermal.to_mapping()}
    effects_out, refinements = [], []
    named_keys: set = set()      # the candidates that gave a named effect
    for i, (d, th, sd) in enumerate(zip(final.designs, final.theta, final.sd)):
        eff = d.effect
        applied = eff.apply(th, ctx, upd)
        if eff.base:
            refinements.append({"name": "refinement", "parameters": dict(zip(eff.params, map(float, th))),
                                "applied": applied})
            continue
        named = eff.named(th, sd, ctx)
        if not named:
            _, words = eff.significant(th, sd, ctx)
            refinements.append({"name": eff.name, "variant": eff.key, "parameters": eff.parameters(th, sd, ctx),
                                "applied": applied,
                                "why": f"within the tuning tolerance ({words}): a nominal value a few % off, "
                                       f"not missing physics"})
            continue
        named_keys.add(eff.key)
        imp = drop_one_improvement(sel, chosen, i)
        for name, params, words in named:
            if any(e["name"] == name for e in effects_out):
                continue
            ev_eff = eff if name == eff.name else fx.SensorGain()
            effects_out.append({"name": name, "variant": eff.key, "parameters": params,
                                "evidence": _evidence(ev_eff, found, th, sd, words),
                                "improvement": float(imp), "model_update": applied})
    effects_out.sort(key=lambda e: -e["improvement"])
    # held-out before/after by multiple shooting
    _, held = sel.train, sel.held
    before, errs_b = residual_table(ctx, [], [], held)
    after, errs_a = residual_table(ctx, held_fit.designs, held_fit.theta, held)
    # the updated model without the named effects (refinements and within-tolerance
    # parameter changes refitted alone): what the named effects alone improve on
    kept = [d for d in held_fit.designs if d.effect.key not in named_keys]
    ref_fit = sel.fit(kept) if len(kept) < len(held_fit.designs) else held_fit
    refined, _ = residual_table(ctx, ref_fit.designs, ref_fit.theta, held)
    cand_rows = []
    for key, row in sorted(table.items(), key=lambda kv: -kv[1]["net"]):
        cand_rows.append({"candidate": key, "effect": row["effect"].name,
                          "loglik_gain": float(row["gain"]), "net_of_penalty": float(row["net"]),
                          "t_stat": float(row["tstat"]), "parameters": row["k"],
                          "held_out_rms_ratio": float(row["improvement"]),
                          "selected": bool(row.get("selected", False))})
    extras_upd = None
    if "extras" in upd:
        extras_upd = upd.pop("extras")
    upd_clean = {k: v for k, v in upd.items() if k in ("machine", "name", "description", "parameters",
                                                       "rated", "converter", "sensors", "load")}
    upd_clean["description"] = f"updated by rig diagnose from {Path(str(recording)).name}"
    diag = Diagnosis(machine=sig.machine, path=path, effects=effects_out, refinements=refinements,
                     fit_before=before, fit_after=after, fit_refined=refined, findings=found, candidates=cand_rows,
                     notes=notes, updated_model=upd_clean, updated_extras=extras_upd, context=ctx,
                     recording=recording_info(sig))
    diag.extra.update(errs_before=errs_b, errs_after=errs_a, base_fit=base_fit, held_fit=held_fit,
                      selector=sel)
    diag.wall_time = time.monotonic() - t0
    if rerun:
        from drive_core.errors import RigError

        from .reproduce import reproduce
        where = (Path(report_dir) / "rerun" if report_dir is not None else
                 Path(json_out).with_suffix(".rerun") if json_out is not None else None)
        try:
            diag.reproduction = reproduce(recording, diag, out_dir=where)
        except RigError as exc:
            diag.reproduction = {"refused": str(exc)}
    if json_out is not None:
        write_outputs(diag, Path(json_out), Path(model_out) if model_out else None)
    if report_dir is not None:
        from .report import write_report
        write_report(diag, Path(report_dir))
    diag.wall_time = time.monotonic() - t0
    if json_out is not None:
        Path(json_out).write_text(json.dumps(_clean(diag.as_json()), indent=2))
    return diag


def not_analysed(recording, reason: str) -> dict:
    """The contract's document for a recording that could not be analysed (no ``effects``:
    an empty list would say "nothing missing")."""
    return {"status": "not_analysed", "reason": reason, "recording": {"path": str(recording)}}


def recording_info(sig) -> dict:
    """The contract's ``recording`` object: the grid the comparison ran on and the timing
    given or estimated (:func:`drive_diagnosis.signals.prepare` fills ``sig.recording``)."""
    out = {"sample_period": float(sig.dt), "samples": int(sig.n),
           "duration": float(sig.t[-1] - sig.t[0]) if sig.n else 0.0,
           "voltages": sig.v_source, "position_measured": bool(sig.position_measured)}
    out.update(sig.recording)
    return out


def write_outputs(diag: Diagnosis, json_out: Path, model_out: Path | None = None) -> None:
    """The JSON document and the updated machine YAML (+ PMSM extras YAML) beside it."""
    import yaml

    from drive_core.machines import machine_from_mapping

    json_out.parent.mkdir(parents=True, exist_ok=True)
    json_out.write_text(json.dumps(_clean(diag.as_json()), indent=2))
    model_out = model_out or json_out.with_suffix(".model.yaml")
    m = _clean(diag.updated_model)
    unknown = tuple(getattr(getattr(diag.context, "spec", None), "unknown", ()) or ())
    try:
        # validate what the rig will load (a recorded machine with unknown electrical
        # parameters as such: it describes the recording, it cannot be simulated)
        machine_from_mapping(m, "updated model", partial=bool(unknown))
    except Exception as exc:  # a fitted value outside the loader's rules: say so in the file
        m["description"] += f" (WARNING: does not validate: {exc})"
    head = ("# machine file written by rig diagnose (loadable by drive_core.machines.load_machine)\n"
            if not unknown else
            f"# machine file written by rig diagnose; {', '.join(unknown)} unknown (not in the recording's "
            f"sidecar): a description of the recorded machine, not a plant the rig can simulate\n")
    model_out.write_text(head + yaml.safe_dump(m, sort_keys=False))
    if diag.updated_extras:
        ex = model_out.with_name(model_out.stem + ".extras.yaml")
        head = ("# IM nominal-model extras (thermal / deep-bar switches and bar shares; read back by "
                "rig diagnose --model) fitted by rig diagnose\n" if diag.machine == "induction" else
                "# PMSM extras (drive_core.pmsm_params.PMSMExtras.from_mapping) fitted by rig diagnose\n")
        ex.write_text(head
                      + yaml.safe_dump(_clean(diag.updated_extras), sort_keys=False))
