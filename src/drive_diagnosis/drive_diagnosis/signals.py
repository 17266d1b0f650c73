"""Recording -> validated signals on one uniform time grid, and the nominal model.

Input is a rosbag2/MCAP recording or a CSV with its sidecar (``shared/design/rig-contract.md``,
"CSV recordings"), read by :mod:`drive_rig.bagio`. The diagnosis needs, on the sample grid
``t_k = t_0 + k dt`` of the phase currents:

* currents: DC ``ia``; PMSM ``ia, ib, ic`` (or ``id, iq`` columns), turned into the rotor
  frame with ``theta_e = p theta_m`` (amplitude-invariant Park, d axis on the magnet, the
  encoder zero aligned with it as in the rig); induction machine ``ia, ib, ic`` in the
  stationary frame (Clarke; the rotor-flux frame is the diagnosis's reconstruction,
  :mod:`drive_diagnosis.im_equations`);
* motion: the unwrapped angle ``theta_m`` (preferred: every speed and acceleration is a
  difference of it) or, failing that, the speed ``omega_m``;
* voltages, optional: the references ``va_ref..`` (passed through the *nominal* converter
  model, so that a converter effect such as dead time is left in the residual) or the
  applied voltages ``va..`` (period averages stamped at the end of their period);
* the load-machine torque command (through the nominal load lag), required: the mechanical
  equation needs the load torque, and a load left out would be named as missing physics
  (record a column of zeros for an unloaded shaft);
* winding/magnet temperatures, optional, at any rate (slow signals: interpolated and held).

Checks (each a :class:`~drive_core.errors.RigError` that names the problem): missing
signals, too short (< 0.2 s or < 400 samples), gaps over half of the recording, NaN/inf in a
used signal beyond 0.5 % of the samples (isolated ones are interpolated, with a note).
Irregular sampling and gaps (a host polling a drive) are resampled onto a uniform grid with
the gaps left out of every fit (:func:`uniform_grid`). Signals on another time base (mixed rates) are interpolated
linearly onto the current grid, with a note; a fast signal sampled more than 20 times slower than
the currents is refused (temperatures are slow signals, taken at any rate).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drive_core.errors import RigError
from drive_core.machines import MachineSpec, load_machine
from drive_core.yamlio import safe_load

from .timing import delayed

USED_TOPICS = ("phase_currents", "phase_voltages", "voltage_command", "shaft", "load_torque_command",
               "temperature_stator", "temperature_rotor", "description")
MIN_DURATION = 0.2
MIN_SAMPLES = 400


@dataclass
class NominalModel:
    """The nominal model the diagnosis compares against.

    Attributes
    ----------
    spec : MachineSpec
        Machine, converter, sensors and load machine (the machine YAML the rig loads).
    extras : PMSMExtras or None
        PMSM non-ideal parts the nominal model already carries (flux harmonics, cogging,
        iron loss), from a rig recording's description (the plant's ``harmonics``/``cogging``
        switches applied to :func:`drive_core.pmsm_params.grcar_pmac_extras`), or from the
        model file's ``<stem>.extras.yaml``; a sidecar or a foreign description naming only
        the machine carries none (no iron loss unless ``thermal.k_h``/``k_e`` are given).
    source : str
        Where the model came from (for the report).
    """

    spec: MachineSpec
    extras: object = None
    source: str = ""
    #: DC: the plant stage's ``thermal_speedup`` of the described run (divides ``C_w``)
    thermal_speedup: float = 1.0

    @property
    def machine(self) -> str:
        return self.spec.machine


@dataclass
class DriveSignals:
    """Validated, uniformly sampled signals of one recording (SI units).

    Arrays have ``n`` samples at ``t``; ``None`` marks what was not recorded.
    """

    machine: str
    t: np.ndarray
    dt: float
    theta_m: np.ndarray          # [rad], unwrapped (integrated from omega_m if only speed)
    omega_m: np.ndarray          # [rad/s] (recorded, or from theta_m)
    position_measured: bool
    i_a: np.ndarray | None = None        # DC armature current [A]
    i_abc: np.ndarray | None = None      # (n, 3) phase currents [A]
    i_d: np.ndarray | None = None
    i_q: np.ndarray | None = None
    v: np.ndarray | None = None          # DC: voltage applied over [t_k, t_k+1] [V]
    v_d: np.ndarray | None = None        # PMSM: over [t_k, t_k+1], rotor frame [V]
    v_q: np.ndarray | None = None
    i_alpha: np.ndarray | None = None    # induction: stator current, stationary frame [A]
    i_beta: np.ndarray | None = None
    v_s: np.ndarray | None = None        # induction: complex stator voltage over [t_k, t_k+1] [V]
    v_source: str = "none"               # "command" | "applied" | "none"
    # "command": the phase references on the grid (n, 3) [V] and the nominal inverter's limit they
    # went through (hexagon with overmodulation, else the circle): effects.deadtime_secant
    v_abc_ref: np.ndarray | None = None
    overmodulation: bool = False
    T_L: np.ndarray | None = None        # load torque at t_k through the nominal lag [N m]
    temp_stator: np.ndarray | None = None
    temp_rotor: np.ndarray | None = None
    notes: list = field(default_factory=list)
    source: str = ""
    #: the recording's timing as used (contract "Diagnosis output", ``recording``): the
    #: voltage-reference delay given or estimated (:mod:`.timing`), the grid, ...
    recording: dict = field(default_factory=dict)
    iq_only: bool = False                # PMSM: iq recorded without id (id taken as 0)
    #: samples interpolated across a gap of the original recording (never fitted), or None
    in_gap: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def has_voltage(self) -> bool:
        return self.v_source != "none"


def load_recording(path: str | Path):
    """Read a bag directory / ``.mcap`` or a ``.csv`` (with sidecar) into a Recording."""
    from drive_rig.bagio import read_bag, read_csv

    p = Path(path)
    if not p.exists():
        raise RigError(f"recording {p} does not exist")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if p.suffix.lower() == ".csv":
            return read_csv(p)
        # only what the diagnosis uses (decoding every topic of a long run costs seconds)
        return read_bag(p, topics=USED_TOPICS)


def nominal_model(rec, model_file: str | Path | None = None) -> NominalModel:
    """The nominal model: ``model_file`` if given, else the recording's own description.

    Raises
    ------
    RigError
        Neither a model file nor a machine in the recording's description/sidecar.
    """
    from drive_core.pmsm_params import CoggingParams, FluxHarmonics, grcar_pmac_extras

    desc = rec.description if isinstance(rec.description, dict) else {}
    if model_file is not None:
        spec = load_machine(Path(model_file), partial=True)   # a model of the recorded machine
        source = f"model file {model_file}"
        extras_map = None
        mf = Path(model_file)
        side = mf.with_name(mf.stem + ".extras.yaml")
        if side.exists():
            extras_map = safe_load(side.read_text())
    else:
        spec = rec.machine
        if spec is None:
            raise RigError(f"{rec.path}: the recording names no machine (no description in the bag, "
                           f"no sidecar); give the nominal model with --model FILE")
        source = f"the recording's {'sidecar' if rec.source == 'csv' else 'description'}"
        extras_map = None
    extras = None
    if spec.machine == "pmsm":
        from drive_core.pmsm_params import PMSMExtras
        nodes = desc.get("nodes")
        plant_node = nodes.get("plant") if isinstance(nodes, dict) else None     # the rig's own run
        if extras_map is not None:
            extras = PMSMExtras.from_mapping(_no_iron_loss_unless_given(extras_map), "model extras")
        elif not isinstance(plant_node, dict):
            # a sidecar / foreign description: the machine it names and nothing else (the
            # Grcar PMAC's harmonics, cogging and iron loss are the rig's plant, not every PMSM's)
            extras = PMSMExtras.from_mapping(_no_iron_loss_unless_given({}), "model extras")
            source += " (no flux harmonics, cogging or iron loss: it names none)"
        else:
            plant_cfg = (plant_node.get("parameters", {}) or {})
            extras = grcar_pmac_extras()
            if not plant_cfg.get("harmonics", False):
                extras = extras.replace(flux=FluxHarmonics())
            if not plant_cfg.get("cogging", False):
                extras = extras.replace(cogging=CoggingParams())
            # the plant stage's sized extras (drive_plant.pmsm_plant_stage, parameter "extras")
            extras = extras.with_overrides(plant_cfg.get("extras") or "", "the description's plant.extras")
    elif spec.machine == "induction":
        extras = _im_nominal(desc, extras_map, model_file is not None)
    speedup = 1.0
    if spec.machine == "dc" and model_file is None and spec.parameters.thermal:
        plant_cfg = (desc.get("nodes", {}).get("plant", {}) or {}).get("parameters", {}) or {}
        speedup = float(plant_cfg.get("thermal_speedup", 1.0) or 1.0)
    return NominalModel(spec=spec, extras=extras, source=source, thermal_speedup=speedup)


def _no_iron_loss_unless_given(extras_map) -> dict:
    """A PMSM extras mapping with the iron-loss coefficients ``k_h``, ``k_e`` of the thermal
    section (``P_fe = s^2 (k_h |omega_e| + k_e omega_e^2)``, drive_core.pmsm_params) zero
    unless it gives them (the :class:`PMSMThermalParams` defaults are the Grcar PMAC's)."""
    m = dict(extras_map) if isinstance(extras_map, dict) else extras_map
    if isinstance(m, dict) and (m.get("thermal") is None or isinstance(m.get("thermal"), dict)):
        m["thermal"] = {"k_h": 0.0, "k_e": 0.0, **(m.get("thermal") or {})}
    return m


def _im_nominal(desc: dict, extras_map: dict | None, from_file: bool):
    """The IM's nominal thermal and deep-bar switches: the description's plant parameters
    (``thermal``, ``deep_bar``, ``ambient``, ``thermal_period``, ``thermal_params``,
    ``deep_bar_params``), or for a
    model file its ``<stem>.extras.yaml`` (keys ``thermal``, ``deep_bar``, ``deep_bar_shares``,
    ``ambient``; absent: a plain T circuit with constant parameters)."""
    import json

    from drive_core.im_params import DeepBarRotorParams

    from .im_equations import IMNominal
    if from_file:
        m = extras_map or {}
        shares = m.get("deep_bar_shares") or {}
        deep = bool(m.get("deep_bar", False))
        d = DeepBarRotorParams()
        return IMNominal(thermal=bool(m.get("thermal", False)), deep_bar=deep,
                         ambient=float(m.get("ambient", 20.0)),
                         thermal_params=dict(m.get("thermal_params") or {}),
                         share_R=float(shares.get("share_R", d.share_R)) if deep else 0.0,
                         share_L=float(shares.get("share_L", d.share_L)) if deep else 0.0)
    cfg = (desc.get("nodes", {}).get("plant", {}) or {}).get("parameters", {}) or {}
    tp = cfg.get("thermal_params") or {}
    if isinstance(tp, str):
        tp = json.loads(tp) if tp.strip() else {}
    deep = bool(cfg.get("deep_bar", True)) if cfg else False
    db = cfg.get("deep_bar_params") or {}
    if isinstance(db, str):
        from drive_plant.im_plant_stage import deep_bar_params
        d = deep_bar_params(db) or DeepBarRotorParams()
    else:
        d = DeepBarRotorParams.from_mapping(db, "description plant.deep_bar_params")
    return IMNominal(thermal=bool(cfg.get("thermal", True)) if cfg else False, deep_bar=deep,
                     ambient=float(cfg.get("ambient", 20.0)), thermal_period=float(cfg.get("thermal_period", 0.1)),
                     thermal_params=dict(tp), share_R=d.share_R if deep else 0.0,
                     share_L=d.share_L if deep else 0.0)


def _col(rec, name: str):
    """``(t, values)`` of a contract column, or None when absent or all-NaN."""
    try:
        t, x = rec.column(name)
    except Exception:
        return None
    x = np.asarray(x, dtype=float)
    if len(x) == 0 or not np.isfinite(x).any():
        return None
    return np.asarray(t, dtype=float), x


def _on_grid(name: str, tx, t: np.ndarray, notes: list, required: bool = True,
             slow: bool = False) -> np.ndarray:
    """``tx = (t_s, x)`` on the current grid ``t``: as is when on it, else linear interpolation.

    ``slow``: a slowly varying signal (a temperature: thermal time constants of seconds to
    hours) sampled at any rate, even a single sample, is interpolated linearly between its
    samples and held at the ends; a fast signal sampled more than 20 x slower than the
    currents is refused (its interpolation would be a different signal).
    """
    ts, x = tx
    bad = ~np.isfinite(x)
    if bad.any():
        frac = bad.mean()
        if frac > 0.005 or bad.sum() > 50:
            raise RigError(f"signal {name}: {bad.sum()} of {len(x)} samples are NaN/inf "
                           f"({100 * frac:.1f} %, first at t = {ts[np.argmax(bad)]:.6f} s); "
                           f"too many to interpolate")
        notes.append(f"{name}: {int(bad.sum())} NaN/inf sample(s) interpolated")
        x = np.interp(ts, ts[~bad], x[~bad])
    if len(ts) == len(t) and np.allclose(ts, t, atol=1e-9, rtol=0):
        return x
    if slow:
        period = (ts[-1] - ts[0]) / (len(ts) - 1) if len(ts) > 1 else float("inf")
        notes.append(f"{name}: a slow signal ({len(ts)} sample(s), period {period:.4g} s), interpolated "
                     f"linearly onto the current grid and held at the ends")
        return np.interp(t, ts, x)
    if len(ts) < 2:
        raise RigError(f"signal {name}: only {len(ts)} sample(s)")
    ratio = (t[-1] - t[0]) / max(len(t) - 1, 1) / max((ts[-1] - ts[0]) / (len(ts) - 1), 1e-12)
    if ratio < 1.0 / 20.0:
        raise RigError(f"signal {name} is sampled {1 / ratio:.0f} x slower than the currents; "
                       f"too slow to interpolate onto their grid")
    if ts[0] > t[0] + 2 * (t[1] - t[0]) or ts[-1] < t[-1] - 2 * (t[1] - t[0]):
        notes.append(f"{name}: covers {ts[0]:.4f}..{ts[-1]:.4f} s only, held at the ends")
    notes.append(f"{name}: on its own time base ({len(ts)} samples), interpolated onto the "
                 f"current grid (mixed rates)")
    return np.interp(t, ts, x)


#: a sampling interval longer than this many median periods is a gap (a dropped poll or more)
GAP_PERIODS = 1.5


def uniform_grid(t: np.ndarray, where: str) -> tuple[np.ndarray, float, np.ndarray | None, dict]:
    """The uniform grid the diagnosis runs on, from the current's sample instants ``t``.

    A uniformly sampled recording keeps its own instants. An irregular one (a host polling a
    drive: jitter, dropped samples, gaps; contract "CSV recordings") is resampled onto a
    uniform grid at its median period; grid samples that fall inside a gap (an interval
    longer than :data:`GAP_PERIODS` median periods) are interpolated for continuity only and
    marked in the returned mask, which every equation leaves out, so the recording is in
    effect analysed in segments. Returns ``(t, dt, in_gap or None, info)``; ``info`` (empty
    for a uniform recording) goes to the JSON's ``recording`` and has a ``note``.
    """
    if len(t) < MIN_SAMPLES:
        raise RigError(f"{where}: too short for a diagnosis: {len(t)} samples "
                       f"(need >= {MIN_SAMPLES} and >= {MIN_DURATION} s)")
    d = np.diff(t)
    if not (d > 0).all():
        k = int(np.argmax(d <= 0))
        raise RigError(f"{where}: time not strictly increasing at t = {t[k + 1]:.6f} s")
    dt = float(np.median(d))
    if t[-1] - t[0] < MIN_DURATION:
        raise RigError(f"{where}: too short for a diagnosis: {t[-1] - t[0]:.3f} s "
                       f"(need >= {MIN_DURATION} s)")
    if np.abs(d - dt).max() <= 0.01 * dt:
        return t, dt, None, {}
    gaps = d > GAP_PERIODS * dt
    n = int(math.floor((t[-1] - t[0]) / dt)) + 1
    grid = t[0] + dt * np.arange(n)
    # a grid sample is in a gap if the original interval around it is one
    k = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(d) - 1)
    in_gap = gaps[k]
    covered = 1.0 - float(in_gap.mean())
    if covered < 0.5:
        raise RigError(f"{where}: {int(gaps.sum())} gaps cover {100 * (1 - covered):.0f} % of the recording "
                       f"(median period {dt * 1e3:.3f} ms); too little of it is sampled to analyse")
    edges = np.diff(np.concatenate([[0], in_gap.astype(int), [0]]))
    segments = int(np.sum(edges == -1))
    jitter = float(np.std(d[~gaps]) / dt) if (~gaps).any() else 0.0
    info = {"resampled_to": dt, "original_samples": int(len(t)), "gaps": int(gaps.sum()),
            "segments": segments, "jitter": round(jitter, 4),
            "note": (f"irregular sampling (period jitter {100 * jitter:.1f} % rms, {int(gaps.sum())} gap(s) "
                     f"longer than {GAP_PERIODS:g} periods): resampled linearly onto a uniform "
                     f"{dt * 1e3:.4g} ms grid (the median period); samples inside gaps are left out of "
                     f"every fit ({segments} segment(s))")}
    return grid, dt, in_gap, info


def park(theta_e, x_alpha, x_beta):
    """Rotor-frame components of a stationary-frame vector at ``theta_e`` (rotation by -theta_e)."""
    c, s = np.cos(theta_e), np.sin(theta_e)
    return c * x_alpha + s * x_beta, -s * x_alpha + c * x_beta


def clarke(a, b, c):
    """Amplitude-invariant Clarke transform (zero sequence dropped)."""
    alpha = (2.0 * a - b - c) / 3.0
    beta = (b - c) / math.sqrt(3.0)
    return alpha, beta


def _current(name: str, col, t, notes: list, spec, offset: bool = True) -> np.ndarray:
    """A current sensor's reading on the grid, through the nominal model's sensor calibration:
    the plant's ADC reads ``gain i + offset`` (:mod:`drive_plant.sensors`), so the current the
    model takes is ``(reading - offset) / gain`` (``sensors.current_gain``, ``current_offset``;
    1 and 0 in the machine files, other values in an updated model that carries a fitted
    sensor error). ``offset=False`` for dq columns, where a phase offset has no fixed image."""
    sn = spec.sensors
    x = _on_grid(name, col, t, notes)
    if offset:
        x = x - sn.current_offset
    return x / sn.current_gain


def _phase_currents(rec, spec, t, notes: list, where: str, ia, what: str) -> np.ndarray:
    """The three phase currents ``(n, 3)`` [A] on the grid through the sensor calibration;
    ``what`` says why a missing ``ib``/``ic`` is refused."""
    ib, ic = _col(rec, "ib"), _col(rec, "ic")
    if ib is None or ic is None:
        raise RigError(f"{where}: missing signal: phase currents ib and ic ({what})")
    return np.stack([_current("ia", ia, t, notes, spec), _current("ib", ib, t, notes, spec),
                     _current("ic", ic, t, notes, spec)], axis=1)


def _mean_speed(sig: DriveSignals) -> np.ndarray:
    """Mean speed over each period ``[t_k, t_k+1]`` [rad/s] (angle difference if measured)."""
    if sig.position_measured:
        d = np.diff(sig.theta_m) / sig.dt
        return np.concatenate([d, d[-1:]])
    w = sig.omega_m
    return np.concatenate([0.5 * (w[1:] + w[:-1]), w[-1:]])


def _reference_delay(rec, sig: DriveSignals, estimate, applied: bool = False) -> float:
    """The row delay [rows] at which the recorded voltages are compared (:mod:`.timing`).

    References: the sidecar's ``timing.voltage_ref_delay`` [control periods] if it gives one,
    else estimated from the recording. Applied voltages (period averages): their alignment
    is estimated (the rig stamps the average over ``[t_k-1, t_k]`` at ``t_k``, other loggers at
    the start). Control periods per row from ``timing.control_period`` (else one row = one
    period, said in ``recording``). Recorded in ``sig.recording`` and the notes.
    """
    from .timing import row_delay

    timing = getattr(rec, "timing", None)
    period = getattr(timing, "control_period", None)
    rows_per_period = (period / sig.dt) if period else 1.0
    sig.recording["control_period"] = float(period) if period else sig.dt
    sig.recording["control_period_source"] = "sidecar" if period else "assumed: the sample period"
    if period and abs(sig.dt / period - round(sig.dt / period)) > 0.02:
        sig.notes.append(f"the sample period {sig.dt:.4g} s is not a whole number of control periods "
                         f"({period:.4g} s): the rows are treated as every {sig.dt / period:.2f} periods")
    if applied:
        est = estimate()
        sig.recording.update(applied_voltage_delay_rows=round(est.delay, 4),
                             applied_voltage_delay_sd=round(est.sd, 4),
                             applied_voltage_delay_source="estimated")
        sig.notes.append(f"applied voltages aligned with their intervals at a delay of {est.delay:+.2f} rows "
                         f"(estimated; -1: averages stamped at the end of their interval, as the rig does)")
        return est.delay
    given = getattr(timing, "voltage_ref_delay", None)
    if given is not None:
        sig.recording.update(voltage_ref_delay=float(given), voltage_ref_delay_source="sidecar")
        sig.notes.append(f"voltage references applied {given:g} control period(s) after their sample "
                         f"(the sidecar's timing.voltage_ref_delay)")
        return row_delay(float(given), rows_per_period)
    est = estimate()
    sig.recording.update(est.as_json(rows_per_period), voltage_ref_delay_source="estimated")
    d_p = sig.recording["voltage_ref_delay"]
    sig.notes.append(f"voltage-reference delay estimated from the recording: {d_p:.2f} +- "
                     f"{est.sd / rows_per_period:.2f} control period(s) (0: applied at once; "
                     f"{est.delay:+.2f} rows); the references are compared as applied then")
    return est.delay


def _stator_voltages(rec, spec, sig: DriveSignals, t, n: int, notes: list, i_abc,
                     overmodulation: bool, estimate=None):
    """The stationary-frame stator voltage ``(v_alpha, v_beta)`` [V] per period, or None.

    References pass through the nominal
    :class:`~drive_plant.three_phase_plant.ThreePhaseInverter` (limits, ``overmodulation``,
    the nominal dead time with the signs of the measured currents at ``t_k``; kept on ``sig``
    as ``v_abc_ref`` for the dead-time regressor); applied voltages (period averages stamped at
    the period's end) are shifted onto their period. Sets ``sig.v_source``.
    """
    refs = [_col(rec, c) for c in ("va_ref", "vb_ref", "vc_ref")]
    apps = [_col(rec, c) for c in ("va", "vb", "vc")]
    if all(r is not None for r in refs):
        from drive_plant.three_phase_plant import ThreePhaseInverter
        inv = ThreePhaseInverter(spec.converter, overmodulation=overmodulation)
        vr = np.stack([_on_grid(c, r, t, notes) for c, r in zip(("va_ref", "vb_ref", "vc_ref"), refs)], 1)
        if estimate is not None:
            al, be = clarke(vr[:, 0], vr[:, 1], vr[:, 2])
            vr = delayed(vr, _reference_delay(rec, sig, lambda: estimate(al + 1j * be)))
        iab = i_abc if i_abc is not None else np.zeros((n, 3))
        vab = np.array([inv.applied_vector(tuple(vr[k]), tuple(iab[k])) for k in range(n)])
        sig.v_source = "command"
        sig.v_abc_ref, sig.overmodulation = vr, inv.overmodulation
        return vab[:, 0], vab[:, 1]
    if all(a is not None for a in apps):
        va = np.stack([_on_grid(c, r, t, notes) for c, r in zip(("va", "vb", "vc"), apps)], 1)
        if estimate is not None:
            al, be = clarke(va[:, 0], va[:, 1], va[:, 2])
            va = delayed(va, _reference_delay(rec, sig, lambda: estimate(al + 1j * be), applied=True))
        else:
            va = np.concatenate([va[1:], va[-1:]])   # the rig's: stamped at the end of its period
        sig.v_source = "applied"
        return clarke(va[:, 0], va[:, 1], va[:, 2])
    return None


def _prepare_im(rec, spec, sig: DriveSignals, t, n: int, notes: list, where: str, ia) -> None:
    """Induction machine: stationary-frame stator current and voltage (seed 000's rig).

    Voltage references pass through the nominal :class:`~drive_plant.im_plant.ThreePhaseInverter`
    with overmodulation (the IM plant's default) and the nominal dead time, with the signs of
    the measured currents at ``t_k``; applied voltages (period averages stamped at the
    period's end) are shifted onto their period.
    """
    iabc = _phase_currents(rec, spec, t, notes, where, ia, "an induction-machine recording needs all three")
    sig.i_abc = iabc
    sig.i_alpha, sig.i_beta = clarke(iabc[:, 0], iabc[:, 1], iabc[:, 2])
    from .timing import im_delay
    f_s = spec.parameters.p * float(np.percentile(np.abs(sig.omega_m), 99)) / (2 * math.pi) + 5.0
    v = _stator_voltages(rec, spec, sig, t, n, notes, iabc, overmodulation=True,
                         estimate=lambda vs: im_delay(sig.i_alpha + 1j * sig.i_beta, vs, iabc, sig.dt, f_s))
    if v is not None:
        sig.v_s = v[0] + 1j * v[1]


def prepare(rec, model: NominalModel) -> DriveSignals:
    """Turn a Recording into :class:`DriveSignals` for ``model``'s machine (all checks here)."""
    spec = model.spec
    kind = spec.machine
    where = f"recording {rec.path}"
    notes: list[str] = []
    if kind not in ("dc", "pmsm", "induction"):
        raise RigError(f"{where}: diagnosis of a {kind!r} machine is not implemented "
                       f"(dc, pmsm and induction are); see docs/diagnosis.md")
    ia = _col(rec, "ia")
    if kind == "induction" and ia is None:
        raise RigError(f"{where}: missing signal: phase currents ia, ib, ic (topic /rig/plant/phase_currents "
                       f"or CSV columns); the induction machine's diagnosis needs the stator current "
                       f"in the stationary frame (id/iq columns name no rotor-flux angle it could use)")
    if ia is None and not (kind == "pmsm" and _col(rec, "iq") is not None):
        raise RigError(f"{where}: missing signal: phase current ia (topic /rig/plant/phase_currents "
                       f"or CSV column ia); the diagnosis needs the measured current")
    base = ia if ia is not None else _col(rec, "iq")
    t, dt, in_gap, grid_info = uniform_grid(base[0], where)
    if grid_info:
        notes.append(grid_info.pop("note"))
    th = _col(rec, "theta_m")
    om = _col(rec, "omega_m")
    if th is None and om is None:
        raise RigError(f"{where}: missing signal: shaft position theta_m or speed omega_m "
                       f"(topic /rig/plant/shaft); the mechanical comparison needs the motion")
    if th is not None:
        theta = _on_grid("theta_m", th, t, notes)
        omega = _on_grid("omega_m", om, t, notes) if om is not None else np.gradient(theta, dt)
        pos = True
    else:
        omega = _on_grid("omega_m", om, t, notes)
        theta = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * dt)])
        pos = False
        notes.append("no shaft position recorded: angle integrated from the speed (order "
                     "spectra against angle are approximate)")
    sig = DriveSignals(machine=kind, t=t - t[0], dt=dt, theta_m=theta, omega_m=omega,
                       position_measured=pos, notes=notes, source=str(rec.path), in_gap=in_gap)
    sig.recording.update(grid_info)
    n = len(t)
    # load torque: command through the nominal load machine's lag (exact per period)
    tl = _col(rec, "torque_load_cmd")
    if tl is not None:
        cmd = np.clip(_on_grid("torque_load_cmd", tl, t, notes), -spec.load.T_max, spec.load.T_max)
        a = math.exp(-dt / spec.load.tau)
        T_L = np.empty(n)
        T_L[0] = 0.0
        for k in range(n - 1):
            T_L[k + 1] = cmd[k] + (T_L[k] - cmd[k]) * a
        sig.T_L = T_L
    for col, attr in (("temp_stator", "temp_stator"), ("temp_rotor", "temp_rotor")):
        c = _col(rec, col)
        if c is not None:
            setattr(sig, attr, _on_grid(col, c, t, notes, slow=True))
    if kind == "dc":
        sig.i_a = _current("ia", ia, t, notes, spec)
        if not spec.electrical_known:
            return _mechanical_only(sig, spec, tl, where)
        ref = _col(rec, "va_ref")
        app = _col(rec, "va")
        if ref is not None:
            from drive_plant.converter import HBridgeConverter
            conv = HBridgeConverter(spec.converter)
            vr = _on_grid("va_ref", ref, t, notes)
            from .timing import dc_delay
            d = _reference_delay(rec, sig, lambda: dc_delay(sig.i_a, vr, _mean_speed(sig)))
            vr = delayed(vr, d)
            sig.v = np.array([conv.applied_voltage(float(vr[k]), float(sig.i_a[k])) for k in range(n)])
            sig.v_source = "command"
        elif app is not None:
            from .timing import dc_delay
            va = _on_grid("va", app, t, notes)
            d = _reference_delay(rec, sig, lambda: dc_delay(sig.i_a, va, _mean_speed(sig)), applied=True)
            sig.v = delayed(va, d)
            sig.v_source = "applied"
    elif kind == "induction":
        _prepare_im(rec, spec, sig, t, n, notes, where, ia)
    else:
        p = spec.parameters.p
        # the encoder reads below the true angle by half a count on average: the currents and
        # the voltages are turned at the same (corrected) angle
        half = math.pi / spec.sensors.encoder_cpr
        the = p * (theta + half)
        if ia is not None:
            iabc = _phase_currents(rec, spec, t, notes, where, ia,
                                   "a PMSM recording needs all three, or id/iq columns")
            sig.i_abc = iabc
            al, be = clarke(iabc[:, 0], iabc[:, 1], iabc[:, 2])
            sig.i_d, sig.i_q = park(the, al, be)
        else:
            idc = _col(rec, "id")
            sig.i_q = _current("iq", _col(rec, "iq"), t, notes, spec, offset=False)
            if idc is None:
                # a current-controlled drive that logs iq alone holds id at its reference (0 below
                # base speed); the electrical d-axis equation then cannot be formed
                sig.i_d = np.zeros(n)
                sig.iq_only = True
                notes.append("iq recorded without id: id taken as 0 (a drive that logs iq alone holds id "
                             "at zero); the electrical equations need both, so the mechanical path only")
            else:
                sig.i_d = _current("id", idc, t, notes, spec, offset=False)
        the_mid = p * (0.5 * (theta + np.concatenate([theta[1:], theta[-1:] + omega[-1:] * dt])) + half)
        if sig.iq_only or not spec.electrical_known:
            return _mechanical_only(sig, spec, tl, where)
        from .timing import pmsm_delay
        we = p * _mean_speed(sig)
        v = _stator_voltages(rec, spec, sig, t, n, notes, sig.i_abc, overmodulation=False,
                             estimate=lambda vs: pmsm_delay(sig.i_d, sig.i_q, vs, the_mid, we, sig.i_abc))
        if v is not None:
            sig.v_d, sig.v_q = park(the_mid, v[0], v[1])
    return _finish(sig, tl, where)


def _mechanical_only(sig: DriveSignals, spec, tl, where: str) -> DriveSignals:
    """The mechanical path alone, whatever voltages the recording has (named in the notes)."""
    if not spec.electrical_known:
        unknown = [k for k in spec.unknown]
        sig.notes.append(f"electrical parameter(s) {', '.join(unknown)} not given (a current-controlled "
                         f"drive's sidecar): the electrical equations cannot be formed, mechanical path only")
    return _finish(sig, tl, where)


def _finish(sig: DriveSignals, tl, where: str) -> DriveSignals:
    if tl is None:
        # checked last, so that a missing current or motion is named first
        raise RigError(f"{where}: missing signal: load-torque command torque_load_cmd (topic "
                       f"/rig/load/torque_command or CSV column torque_load_cmd); the mechanical equation "
                       f"J domega_m/dt = T_e - B omega_m - T_L needs the load torque, and a load left out "
                       f"would be named as missing physics (friction, inertia, torque constant); for an "
                       f"unloaded shaft record a column of zeros")
    if not sig.has_voltage and not any("mechanical path only" in x for x in sig.notes):
        sig.notes.append("no voltages recorded (current-controlled drive): mechanical path only")
    return sig
