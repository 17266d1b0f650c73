"""Re-run the recorded experiment with the nominal and the updated model (issue 5, item 6).

A recording of the rig carries its experiment in its description (``scenario``,
``parameters``, ``nodes`` with each node's package, executable and configuration, ``seed``,
``dt``, ``duration``; :meth:`drive_rig.scenarios.Scenario.describe`). :func:`reproduce`
rebuilds that experiment node for node (:func:`recorded_scenario`) and runs it composed
(:class:`drive_rig.composed.ComposedRun`, the same stages as the ROS graph) twice:

* **nominal**: every node as recorded (the plant on the description's model);
* **updated**: the same nodes and configurations - the controller, supervisor, estimators
  and scenario are the real drive's and stay as recorded - with only the plant node on the
  model ``rig diagnose`` wrote (:func:`updated_plant_config`): ``machine_overrides`` = the
  updated machine file's sections; PMSM: the plant stage's ``extras`` = the updated extras
  file (flux harmonics, cogging, saturation, thermal); induction machine: the plant stage's
  ``deep_bar``, ``deep_bar_params`` (bar shares), ``thermal``, ``thermal_params``,
  ``ambient``, ``thermal_period`` from the IM extras file.

Each re-run is written to a bag with the recording's topics, read back and prepared with the
*same* nominal model as the recording (:func:`drive_diagnosis.signals.prepare`: the same
Park/Clarke transforms, converter and load lag), and compared with the recording over the
whole run, per signal (:func:`compare`): the rms difference

    rms = sqrt(mean((x_rerun - x_recorded)^2)),   NRMSE = rms / std(x_recorded),

and ``ratio = rms_nominal / rms_updated`` (> 1: the updated model reproduces the recording
better). Signals: DC ``theta_m, omega_m, i_a, v_a``; PMSM ``theta_m, omega_m, i_d, i_q,
v_d, v_q`` (rotor frame, ``theta_e = p theta_m``); induction machine ``theta_m, omega_m,
i_alpha, i_beta, v_alpha, v_beta`` (stationary frame: an angle drift between the runs shows
in them as a large difference) and ``i_d, i_q`` in the rotor-flux frame the nominal current
model reconstructs from each trace's own currents and speed (the diagnosis's frame);
voltages only where recorded.

The comparison is closed loop: each re-run has its own controller, so a missing torque
(friction, inertia, a load the model leaves out) shows in the nominal re-run as a different
torque-producing current at nearly the same speed (the speed loop makes the speed), and the
updated re-run matches the recording's current. Effects the plant does not carry (reported
only by the diagnosis: PMSM winding and magnet drift, the IM's thermal drift, Stribeck
friction beyond a breakaway torque, DC cogging or saturation) cannot be reproduced; the
notes say which.

A recording without a rig scenario in its description (a foreign bag, a CSV) is refused
with a :class:`~drive_core.errors.RigError` ("the experiment cannot be re-run: ...").
"""

from __future__ import annotations

import copy
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drive_core.errors import RigError
from .im_effects import MIN_SHARE   # a model file from elsewhere may carry shares outside (0, 1]

#: the machine-file sections the updated model hands the plant as ``machine_overrides``
MACHINE_SECTIONS = ("parameters", "rated", "converter", "sensors", "load")
#: the contract topics a re-run writes (only those the recording has)
RERUN_TOPICS = ("phase_currents", "phase_voltages", "voltage_command", "shaft", "load_torque_command",
                "temperature_stator", "temperature_rotor", "current_reference", "speed_reference")
#: the sensitivity floor's imperceptible model change: the updated plant's J times (1 + FLOOR_J).
#: A closed loop with quantised sensors amplifies any change that flips one quantisation step
#: into a difference of the size of the sensor noise (measured on a 2 s DC benchmark recording
#: with the truth plant: 1e-6, 1e-5 and 1e-4 give the same floor, i_a 0.0032-0.0033 A rms;
#: 1e-8 flips nothing and gives zero, and so did 1e-6 on another model: the change must be
#: large enough to flip a step for sure, and 1e-4 of J is still physically nothing)
FLOOR_J = 1e-4
#: the signal carrying the torque in each machine's figure, and its label
TORQUE_CURRENT = {"dc": ("i_a", "armature current i_a [A]"), "pmsm": ("i_q", "q-axis current i_q [A]"),
                  "induction": ("i_q", "torque current i_q [A] (rotor-flux frame)")}
#: units of the compared signals
UNITS = {"theta_m": "rad", "omega_m": "rad/s", "i_a": "A", "v_a": "V", "i_d": "A", "i_q": "A",
         "v_d": "V", "v_q": "V", "i_alpha": "A", "i_beta": "A", "v_alpha": "V", "v_beta": "V"}


def _refuse(why: str) -> RigError:
    return RigError(f"the experiment cannot be re-run: {why} (the diagnosis itself does not need it)")


# ------------------------------------------------------------------ the recorded experiment
def recorded_scenario(description: dict, where: str = "the recording"):
    """The experiment of a rig recording, node for node as its description records it.

    Parameters
    ----------
    description : dict
        The bag's description (:meth:`drive_rig.scenarios.Scenario.describe`).
    where : str
        The recording, for the messages.

    Returns
    -------
    drive_rig.scenarios.Scenario
        Same scenario name, parameters, duration, ``record_every`` and nodes (package,
        executable, stage, configuration) as recorded.

    Raises
    ------
    RigError
        No rig scenario in the description (foreign bag, CSV), an unknown scenario or node
        executable, no plant node, or no duration.
    """
    from drive_rig import scenarios
    from drive_rig.scenarios import EXECUTABLES, NodeSpec, Scenario

    d = description if isinstance(description, dict) else {}
    name = d.get("scenario")
    if not name:
        raise _refuse(f"{where} names no rig scenario in its description (a recording from elsewhere "
                      f"or a CSV: only an experiment of the rig can be run again)")
    if name not in scenarios.names():
        raise _refuse(f"{where} was recorded by scenario {name!r}, which this rig does not know")
    nodes_d = d.get("nodes")
    if not isinstance(nodes_d, dict) or "plant" not in nodes_d:
        raise _refuse(f"{where}'s description of scenario {name!r} records no plant node")
    nodes = {}
    for node, n in nodes_d.items():
        key = (n.get("package"), n.get("executable")) if isinstance(n, dict) else (None, None)
        if key not in EXECUTABLES:
            raise _refuse(f"{where}'s node {node!r} runs {key[0]}/{key[1]}, not an executable of the rig")
        nodes[node] = NodeSpec(key[0], key[1], EXECUTABLES[key], dict(n.get("parameters") or {}))
    duration = d.get("duration")
    if not isinstance(duration, (int, float)) or not duration > 0:
        raise _refuse(f"{where}'s description gives no duration (got {duration!r})")
    return Scenario(name=name, title=str(d.get("title", name)), duration=float(duration), nodes=nodes,
                    parameters=dict(d.get("parameters") or {}), analysis=dict(d.get("analysis") or {}),
                    record_every=int(d.get("record_every", 1) or 1))


def updated_plant_config(plant_config: dict, machine: str, updated_model: dict,
                         updated_extras: dict | None, notes: list | None = None) -> dict:
    """The plant node's configuration with the updated model (the module docstring).

    Parameters
    ----------
    plant_config : dict
        The recorded plant node's configuration.
    machine : str
        ``"dc"``, ``"pmsm"`` or ``"induction"``.
    updated_model : dict
        The updated machine file (:attr:`drive_diagnosis.diagnose.Diagnosis.updated_model`).
    updated_extras : dict or None
        PMSM: :class:`drive_core.pmsm_params.PMSMExtras` sections; induction machine: the
        switches ``thermal``, ``deep_bar``, ``deep_bar_shares``, ``thermal_params``,
        ``ambient``, ``thermal_period`` (what :func:`drive_diagnosis.diagnose.write_outputs`
        writes to ``<stem>.extras.yaml``).
    notes : list, optional
        Receives what had to be adapted: a fitted bar share outside the plant's ``(0, 1]``
        (:class:`drive_core.im_params.DeepBarRotorParams`) is passed clipped to
        ``[MIN_SHARE, 1]``; both shares 0 switch the plant's deep bar off.
    """
    cfg = dict(plant_config)
    ovr = {s: copy.deepcopy(updated_model[s]) for s in MACHINE_SECTIONS if updated_model.get(s)}
    cfg["machine_overrides"] = json.dumps(ovr, default=float)
    ex = updated_extras or {}
    if machine == "pmsm" and ex:
        cfg["extras"] = json.dumps(ex, default=float)
    elif machine == "induction" and ex:
        deep = bool(ex.get("deep_bar", False))
        shares = ex.get("deep_bar_shares") or {}
        sh = {k: float(shares[k]) for k in ("share_R", "share_L") if k in shares}
        if deep and sh and max(sh.values()) <= 0.0:
            deep = False            # a deep bar with no share in the bars: the plain rotor
            if notes is not None:
                notes.append("deep bar: the updated model's deep_bar has both shares 0, the plain rotor "
                             "(the plant's deep_bar off)")
        cfg["deep_bar"] = deep
        for k, v in sh.items():
            c = min(max(v, MIN_SHARE), 1.0)
            if c != v:
                sh[k] = c
                if notes is not None:
                    notes.append(f"deep bar: the fitted {k} = {v:.4g} is passed to the plant as {c:g} "
                                 f"(a share of Rr or Llr in the bars lies in (0, 1])")
        cfg["deep_bar_params"] = json.dumps(sh) if deep and sh else ""
        cfg["thermal"] = bool(ex.get("thermal", False))
        tp = ex.get("thermal_params") or {}
        cfg["thermal_params"] = json.dumps(tp, default=float) if tp else ""
        for k in ("ambient", "thermal_period"):
            if k in ex:
                cfg[k] = float(ex[k])
    return cfg


def run_to_bag(sc, bag: Path, keys, extra_description: dict | None = None) -> Path:
    """Run scenario ``sc`` composed; write the topics ``keys`` to the bag ``bag``."""
    from drive_rig.bagio import BagWriter
    from drive_rig.composed import ComposedRun, DecimatedSink

    keys = set(keys)
    desc = sc.describe()
    desc.update(extra_description or {})
    stages = sc.stages()
    run = ComposedRun(stages)
    with BagWriter(bag, description=desc) as w:
        def write(key, t_ns, values):
            if key in keys:
                w.write(key, t_ns, values)
        sink = write if sc.record_every == 1 else DecimatedSink(write, run.dt_ns, sc.record_every)
        run.run(sc.duration, sink=sink)
    return bag


# ------------------------------------------------------------------ comparison
def _traces(sig, im_frame=None) -> dict:
    """The compared signals of prepared recording ``sig`` (name -> array)."""
    out = {"omega_m": sig.omega_m}
    if sig.position_measured:
        out["theta_m"] = sig.theta_m
    if sig.machine == "dc":
        out["i_a"] = sig.i_a
        if sig.v is not None:
            out["v_a"] = sig.v
    elif sig.machine == "pmsm":
        out.update(i_d=sig.i_d, i_q=sig.i_q)
        if sig.v_d is not None:
            out.update(v_d=sig.v_d, v_q=sig.v_q)
    else:
        out.update(i_alpha=sig.i_alpha, i_beta=sig.i_beta)
        if im_frame is not None:
            n = min(len(im_frame), sig.n)
            idq = (sig.i_alpha[:n] + 1j * sig.i_beta[:n]) * np.exp(-1j * im_frame[:n])
            out.update(i_d=idq.real, i_q=idq.imag)
        if sig.v_s is not None:
            out.update(v_alpha=sig.v_s.real, v_beta=sig.v_s.imag)
    return {k: np.asarray(v, float) for k, v in out.items() if v is not None}


def _im_frame(sig, nom) -> np.ndarray:
    """The rotor-flux angle the nominal current model reconstructs from ``sig`` (the
    diagnosis's frame, :class:`drive_diagnosis.im_equations.IMModel`)."""
    from .equations import motion_signals
    from .im_equations import IMModel

    a: dict = {}
    motion_signals(sig, a)
    return IMModel(sig, nom, a["w_int"]).frame_k


def _on(t_ref: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    if len(t) == len(t_ref) and np.allclose(t, t_ref, rtol=0, atol=1e-9):
        return x
    return np.interp(t_ref, t, x)


def rms_difference(run: dict, ref: dict, s: str) -> float:
    """``sqrt(mean((x_run - x_ref)^2))`` of signal ``s``, ``run`` put on ``ref``'s grid."""
    e = _on(ref["t"], run["t"], run[s]) - ref[s]
    return float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2)))


def compare(rec: dict, nominal: dict, updated: dict, floor: dict | None = None) -> dict:
    """Per-signal rms difference and NRMSE of each re-run to the recording (module docstring).

    Parameters
    ----------
    rec, nominal, updated : dict
        ``{"t": times [s], name: values}`` on each run's own grid (re-runs are put on the
        recording's grid).
    floor : dict, optional
        The updated re-run with an imperceptible change (:data:`FLOOR_J`): its rms difference
        to ``updated`` is the loop's sensitivity floor ``floor_rms``.

    Returns
    -------
    dict
        ``{name: {unit, nominal_rms, updated_rms, nominal_nrmse, updated_nrmse, ratio[, floor_rms]}}``.
    """
    out = {}
    for s in rec:
        if s == "t" or s not in nominal or s not in updated:
            continue
        scale = float(np.std(rec[s])) or 1.0
        row = {"unit": UNITS.get(s, "")}
        for label, run in (("nominal", nominal), ("updated", updated)):
            r = rms_difference(run, rec, s)
            row[f"{label}_rms"], row[f"{label}_nrmse"] = r, r / scale
        row["ratio"] = row["nominal_rms"] / row["updated_rms"] if row["updated_rms"] > 0 else float("inf")
        if floor is not None and s in floor:
            row["floor_rms"] = rms_difference(floor, updated, s)
        out[s] = row
    return out


# ------------------------------------------------------------------ result
@dataclass
class Reproduction:
    """Result of :func:`reproduce` (``as_json()`` goes into the diagnosis JSON)."""

    scenario: str
    machine: str
    signals: dict
    notes: list
    bags: dict
    not_reproducible: list = field(default_factory=list)
    figure: Path | None = None
    traces: dict = field(default_factory=dict, repr=False)
    wall_time: float = 0.0

    def as_json(self) -> dict:
        return {"scenario": self.scenario, "signals": self.signals, "notes": self.notes,
                "not_reproducible": self.not_reproducible,
                "bags": {k: str(v) for k, v in self.bags.items()},
                "figure": None if self.figure is None else str(self.figure),
                "wall_time_s": round(self.wall_time, 3),
                "definition": "rms of (re-run - recording) over the whole run, per signal; nrmse = rms / "
                              "std(recording); ratio = nominal_rms / updated_rms; floor_rms: rms of (updated "
                              f"re-run with J x (1 + {FLOOR_J:g}) - updated re-run)"}

    def best_ratio(self, signals=None) -> float | None:
        """Largest ``ratio`` over ``signals`` (default: every compared one)."""
        rs = [v["ratio"] for k, v in self.signals.items() if signals is None or k in signals]
        return max(rs) if rs else None

    def markdown(self, figure_name: str | None = None) -> list[str]:
        """The report's lines: method, table, notes, figure."""
        lines = ["## Reproducing the recording", "",
                 f"The recorded experiment (`{self.scenario}`, same nodes, configurations and seed) re-run "
                 f"composed with the plant on the nominal and on the updated model; rms of the difference "
                 f"to the recording over the whole run.", "",
                 "| signal | rms nominal re-run | rms updated re-run | NRMSE nominal | NRMSE updated | ratio "
                 "| sensitivity floor |",
                 "|---|---|---|---|---|---|---|"]
        for s, v in self.signals.items():
            fl = v.get("floor_rms")
            lines.append(f"| {s} [{v['unit']}] | {v['nominal_rms']:.4g} | {v['updated_rms']:.4g} | "
                         f"{v['nominal_nrmse']:.3g} | {v['updated_nrmse']:.3g} | {v['ratio']:.2f} | "
                         f"{'-' if fl is None else f'{fl:.3g}'} |")
        lines += [""] + [f"- {n}" for n in self.notes]
        if figure_name:
            lines += ["", f"![reproduction]({figure_name})"]
        return lines


def _not_reproducible(effects: list, machine: str) -> list[str]:
    """The named effects the updated plant does not carry, in words."""
    out = []
    for e in effects or []:
        upd = str(e.get("model_update", ""))
        if "reported only" in upd or "not written" in upd:
            out.append(f"{e['name']} ({upd})")
        elif e.get("name") == "coulomb_friction" and "stribeck" in str(e.get("variant", "")):
            out.append("coulomb_friction's Stribeck part ("
                       + ("the plant has no breakaway torque: only T_coulomb is carried"
                          if machine == "pmsm" else "carried only as the breakaway torque T_static of the "
                                                    "plant's stick-slip friction, not as the exponential curve")
                       + ")")
    return out


def reproduce(recording, diagnosis=None, model: str | Path | None = None, out_dir: str | Path | None = None,
              figure: bool = True, floor: bool = True, progress=None) -> Reproduction:
    """Re-run the experiment of ``recording`` with the nominal and the updated model, compare.

    Parameters
    ----------
    recording : str or Path
        A bag of the rig (its description names the scenario).
    diagnosis : drive_diagnosis.diagnose.Diagnosis, optional
        Its ``updated_model``/``updated_extras`` and named effects are used.
    model : str or Path, optional
        Instead of ``diagnosis``: the updated machine YAML ``rig diagnose`` wrote
        (``<stem>.model.yaml``; ``<stem>.model.extras.yaml`` beside it is read if present, and
        the named effects from the diagnosis JSON ``<stem>.json`` if there).
    out_dir : str or Path, optional
        Where the re-run bags (``nominal/``, ``updated/``) and the figure go (default: a new
        temporary directory).
    figure : bool
        Draw ``reproduction.png`` in ``out_dir``.
    floor : bool
        A third run, the updated model with ``J (1 + FLOOR_J)``: each signal's ``floor_rms``
        (its difference to the updated re-run) is how far an imperceptibly different model
        drifts in this closed loop, the best any model short of the truth can do.

    Raises
    ------
    RigError
        No scenario of the rig in the recording's description (refused), neither
        ``diagnosis`` nor ``model``, or an updated model the plant refuses.
    """
    import dataclasses
    import shutil
    import time

    from drive_core.errors import ParameterError
    from drive_core.machines import load_machine_with_overrides
    from drive_core.yamlio import safe_load
    from drive_rig.scenarios import NodeSpec

    from .signals import load_recording, nominal_model, prepare

    t0 = time.monotonic()
    rec = load_recording(recording)
    if rec.source != "bag":
        raise _refuse(f"{recording} is a CSV recording (its sidecar describes a machine, not a rig "
                      f"experiment)")
    sc = recorded_scenario(rec.description, str(recording))
    if diagnosis is not None:
        upd_model, upd_extras, effects = diagnosis.updated_model, diagnosis.updated_extras, diagnosis.effects
        machine = diagnosis.machine
    elif model is not None:
        mf = Path(model)
        if not mf.exists():
            raise RigError(f"reproduce: updated model {mf} does not exist")
        upd_model = safe_load(mf.read_text())
        side = mf.with_name(mf.stem + ".extras.yaml")
        upd_extras = safe_load(side.read_text()) if side.exists() else None
        # the diagnosis JSON beside it (``<stem>.json`` of ``<stem>.model.yaml``) names the effects
        js = mf.with_name(mf.name[:-len(".model.yaml")] + ".json") if mf.name.endswith(".model.yaml") else None
        effects = json.loads(js.read_text()).get("effects", []) if js is not None and js.exists() else []
        machine = str(upd_model.get("machine", ""))
    else:
        raise RigError("reproduce: give the diagnosis or the updated model file")
    nom = nominal_model(rec)
    if nom.spec.machine != machine:
        raise RigError(f"reproduce: the updated model is a {machine} machine, the recording a "
                       f"{nom.spec.machine} one")
    out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="rig-reproduce-"))
    out.mkdir(parents=True, exist_ok=True)
    keys = [k for k in RERUN_TOPICS if rec.has(k)]
    plant = sc.nodes["plant"]
    try:
        adapted: list = []
        cfg = updated_plant_config(plant.config, machine, upd_model, upd_extras, adapted)
        sc_upd = dataclasses.replace(sc, nodes=dict(sc.nodes, plant=NodeSpec(
            plant.package, plant.executable, plant.stage, config=cfg)))
        sc_upd.stages()   # validate before running anything
    except ParameterError as exc:
        raise RigError(f"reproduce: the plant refuses the updated model: {exc}") from None
    runs_sc = [("nominal", sc), ("updated", sc_upd)]
    if floor:
        ovr = json.loads(cfg["machine_overrides"])
        J = float(load_machine_with_overrides(plant.config.get("machine", ""), ovr).parameters.J)
        ovr.setdefault("parameters", {})["J"] = J * (1.0 + FLOOR_J)
        runs_sc.append(("floor", dataclasses.replace(sc_upd, nodes=dict(sc_upd.nodes, plant=NodeSpec(
            plant.package, plant.executable, plant.stage, config=dict(cfg, machine_overrides=json.dumps(ovr)))))))
    bags = {}
    for label, s in runs_sc:
        if progress:
            progress(f"re-running {sc.name} ({label} model)")
        bag = out / label
        if bag.exists():
            shutil.rmtree(bag)
        bags[label] = run_to_bag(s, bag, keys, {"rerun_of": str(recording), "rerun_model": label})
    # everything prepared with the recording's nominal model: the same transforms for all
    sig_rec = prepare(rec, nom)
    runs = {}
    for label, r in (("recording", rec), *((k, load_recording(b)) for k, b in bags.items())):
        sig = sig_rec if label == "recording" else prepare(r, nom)
        frame = _im_frame(sig, nom) if machine == "induction" else None
        runs[label] = {"t": sig.t, **_traces(sig, frame)}
    table = compare(runs["recording"], runs["nominal"], runs["updated"], runs.get("floor"))
    missing = _not_reproducible(effects, machine)
    res = Reproduction(scenario=sc.name, machine=machine, signals=table, bags=bags, traces=runs,
                       notes=_notes(table, machine, missing) + adapted, not_reproducible=missing)
    if figure:
        res.figure = overlay_figure(res, out / "reproduction.png")
    res.wall_time = time.monotonic() - t0
    return res


def _notes(table: dict, machine: str, missing: list) -> list[str]:
    s_i = TORQUE_CURRENT[machine][0]
    notes = ["closed loop: each re-run has its own controller (the recorded one, on the recorded nominal "
             "model and gains), so a torque the nominal plant lacks shows as a different torque-producing "
             "current at nearly the same speed; the updated re-run should match the recording's current"]
    for s in (s_i, "theta_m", "omega_m"):
        if s in table:
            v = table[s]
            fl = v.get("floor_rms")
            at = "" if fl is None else (f", sensitivity floor {fl:.3g}" + (
                " (the updated re-run within 2 x the floor)" if v["updated_rms"] <= 2.0 * fl else ""))
            notes.append(f"{s}: rms to the recording {v['nominal_rms']:.4g} -> {v['updated_rms']:.4g} {v['unit']} "
                         f"(x{v['ratio']:.1f}){at}")
    notes.append("the re-runs use the recording's seed: the sensor-noise sequence is the recording's, so "
                 "the exact model gives zero difference (tested); any other model, however close, flips "
                 "quantisation steps of the encoder and ADC somewhere and the loop carries the difference "
                 f"on: the floor is the updated model with J x (1 + {FLOOR_J:g}) against the updated re-run")
    if missing:
        notes.append("not reproducible (the plant does not carry it): " + "; ".join(missing))
    return notes


def overlay_figure(res: Reproduction, path: Path) -> Path:
    """Recording, nominal and updated re-run: speed and the torque-producing current over the
    whole run (left) and on a 40 ms zoom where the nominal re-run's current is farthest off (right)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r, n, u = (res.traces[k] for k in ("recording", "nominal", "updated"))
    s_i, label_i = TORQUE_CURRENT[res.machine]
    rows = [("omega_m", "speed omega_m [rad/s]")] + ([(s_i, label_i)] if s_i in r else [])
    t = r["t"]
    dt = float(np.median(np.diff(t)))
    # zoom: where the nominal re-run's torque current differs most (40 ms mean)
    s_z = rows[-1][0]
    e = np.abs(_on(t, n["t"], n[s_z]) - r[s_z])
    w = max(1, int(round(0.04 / dt)))
    sm = np.convolve(e, np.ones(w) / w, mode="same")
    kz = int(np.argmax(sm))
    z = slice(max(0, kz - w // 2), min(len(t), kz + w // 2))
    fig, axes = plt.subplots(len(rows), 2, figsize=(11, 2.6 * len(rows)), squeeze=False,
                             gridspec_kw={"width_ratios": [2, 1]})
    for row, (s, lab) in enumerate(rows):
        for col, sl in enumerate((slice(None), z)):
            ax = axes[row, col]
            ax.plot(t[sl], r[s][sl], "k", lw=0.8, label="recording")
            ax.plot(t[sl], _on(t, n["t"], n[s])[sl], lw=0.8, label="nominal re-run")
            ax.plot(t[sl], _on(t, u["t"], u[s])[sl], "--", lw=0.8, label="updated re-run")
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(lab)
                v = res.signals.get(s)
                if v:
                    ax.set_title(f"rms to the recording: nominal {v['nominal_rms']:.3g}, updated "
                                 f"{v['updated_rms']:.3g} {v['unit']}", fontsize=8)
            else:
                ax.set_title("zoom", fontsize=8)
        axes[row, 0].legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle(f"Re-running {res.scenario} ({res.machine}): recording vs nominal and updated model")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def ratios(diagnosis_json: dict) -> dict | None:
    """The reproduction ratios of a diagnosis JSON (``rig diagnose --rerun``) for a summary:
    ``{"ratio": {signal: nominal_rms / updated_rms}, "torque_current": that of the
    torque-producing current (DC i_a, PMSM/IM i_q), "theta_m": the angle's}``; ``{"refused":
    why}`` if it was refused; None without a reproduction."""
    rep = (diagnosis_json or {}).get("reproduction")
    if rep is None:
        return None
    if "refused" in rep:
        return {"refused": rep["refused"]}
    r = {s: v["ratio"] for s, v in rep.get("signals", {}).items()}
    s_i = TORQUE_CURRENT.get(diagnosis_json.get("machine"), ("i_q",))[0]
    return {"ratio": r, "torque_current": r.get(s_i), "theta_m": r.get("theta_m"),
            "not_reproducible": rep.get("not_reproducible", []), "wall_time_s": rep.get("wall_time_s")}
