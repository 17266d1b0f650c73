"""Recording contract output: logged rows, the CSV, the sidecar YAML and the truth JSON.

* Decimated log: every ``n``-th control sample, ``t = k Tc``.
* Host-polled log: a host asks the drive for its latest sample at a mean rate of 270-440 Hz
  with Gaussian jitter, occasional late polls, dropped replies and one or two gaps of
  50-250 ms; a reply carries the latest sample completed ``latency`` before the poll.  The
  time column is either the drive's sample time or the host's receive time.
* Columns (SI, mechanical angles): ``t``, currents (``ia[,ib,ic]`` or ``id,iq`` or ``iq``),
  applied ``va..`` (interval average over the period starting at the sample), references
  ``va_ref..``, ``theta_m`` (quantised, unwrapped), ``omega_m`` (the drive's filtered speed),
  ``torque_load_cmd``, ``temp_stator``, ``omega_ref``.
* The sidecar carries the nominal model only; the truth file goes to ``<out>/truth/``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import yaml

from . import params as params_mod
from .simulate import _sig


def log_rows(case: dict, t_ctrl: np.ndarray, Tc: float, rng: np.random.Generator):
    """Rows of the log.

    Parameters
    ----------
    case : dict
    t_ctrl : numpy.ndarray
        Control sample times [s].
    Tc : float
        Control period [s].
    rng : numpy.random.Generator
        Logging stream.

    Returns
    -------
    tuple
        ``(idx, t_log, info)``: control-sample index of each row, its time stamp [s] and a
        description of the logging for the truth file.
    """
    lg = case["logging"]
    N = len(t_ctrl)
    if lg["mode"] == "decimated":
        n = int(lg["decimation"])
        idx = np.arange(0, N, n)
        return idx, idx * Tc, dict(mode="decimated", decimation=n, rate_hz=1.0 / (n * Tc))
    rate = float(lg["mean_rate"])
    drop = float(lg["drop"])
    jit = float(lg["jitter"])
    T_end = N * Tc
    poll_rate = rate / (1.0 - drop)
    polls = []
    t = rng.uniform(0, 1 / poll_rate)
    while t < T_end:
        polls.append(t)
        step = (1.0 + jit * rng.standard_normal()) / poll_rate
        if rng.random() < 0.01:      # a late poll (host scheduler hiccup)
            step *= rng.uniform(2.0, 4.0)
        t += max(step, 0.25 / poll_rate)
    polls = np.array(polls)
    gaps = []
    for _ in range(int(lg["n_gaps"])):
        g0 = rng.uniform(0.5, max(0.6, T_end - 0.8))
        gaps.append([float(g0), float(g0 + rng.uniform(0.05, 0.25))])
    keep = np.ones(len(polls), bool)
    for g0, g1 in gaps:
        keep &= ~((polls >= g0) & (polls < g1))
    keep &= rng.random(len(polls)) >= drop
    polls = polls[keep]
    lat_lo, lat_hi = lg["latency_s"]
    lat = rng.uniform(lat_lo, lat_hi, len(polls))
    idx = np.floor((polls - lat) / Tc + 1e-9).astype(int)
    ok = idx >= 0
    polls, idx = polls[ok], np.minimum(idx[ok], N - 1)
    stamp = polls if lg["timestamp"] == "host" else idx * Tc
    # strictly increasing sample index and time stamp
    sel = [0]
    for j in range(1, len(idx)):
        if idx[j] > idx[sel[-1]] and stamp[j] > stamp[sel[-1]]:
            sel.append(j)
    sel = np.array(sel)
    idx, stamp = idx[sel], stamp[sel]
    info = dict(mode="irregular", mean_rate_hz=rate, jitter_rel=jit, drop_prob=drop,
                gaps_s=gaps, timestamp=lg["timestamp"], latency_s=[lat_lo, lat_hi],
                rows=int(len(idx)), achieved_rate_hz=float(len(idx) / T_end),
                note=("timestamp 'host': t is the host receive time, the row's data are the "
                      "drive sample floor((t - latency)/Tc) Tc" if lg["timestamp"] == "host"
                      else "timestamp 'drive': t is the drive's sample time"))
    return idx, stamp, info


def columns(case: dict) -> list[str]:
    """Column names of a case, in contract order."""
    m = case["machine"]
    c = case["columns"]
    cols = ["t"]
    if m == "dc":
        cols += ["ia"]
    elif c["currents"] == "phase":
        cols += ["ia", "ib", "ic"]
    elif c["currents"] == "dq":
        cols += ["id", "iq"]
    else:
        cols += ["iq"]
    ph = ["a"] if m == "dc" else ["a", "b", "c"]
    if not case["current_controlled"]:
        if c["applied_voltage"]:
            cols += [f"v{x}" for x in ph]
        cols += [f"v{x}_ref" for x in ph]
    cols += ["theta_m"]
    if c["omega"]:
        cols += ["omega_m"]
    cols += ["torque_load_cmd"]
    if c["temp"]:
        cols += ["temp_stator"]
    cols += ["omega_ref"]
    return cols


_FMT = {"t": "%.8f", "theta_m": "%.12g", "temp_stator": "%.1f"}


def write_csv(path: Path, cols: list[str], data: dict, t_log: np.ndarray, idx: np.ndarray):
    """Write the contract CSV (one header row, comma separated)."""
    arrs, fmts = [], []
    phase_i = {"ia": 0, "ib": 1, "ic": 2}
    for c in cols:
        if c == "t":
            a = t_log
        elif c in phase_i:
            a = data["i_meas"][idx, phase_i[c]]
        elif c == "id":
            a = data["idq"][idx, 0]
        elif c == "iq":
            a = data["idq"][idx, 1]
        elif c.endswith("_ref") and c.startswith("v"):
            a = data["v_ref"][idx, "abc".index(c[1])]
        elif c in ("va", "vb", "vc"):
            a = data["v_app"][idx, "abc".index(c[1])]
        elif c == "theta_m":
            a = data["theta_q"][idx]
        elif c == "omega_m":
            a = data["omega_f"][idx]
        elif c == "temp_stator":
            a = data["temp_sensor"][idx]
        else:
            a = np.asarray(data[c])[idx]
        arrs.append(np.asarray(a, float))
        fmts.append(_FMT.get(c, "%.7g"))
    M = np.column_stack(arrs)
    np.savetxt(path, M, fmt=fmts, delimiter=",", header=",".join(cols), comments="")


def sidecar(case: dict, S) -> dict:
    """Sidecar mapping as a user writes it (nominal model only)."""
    m = case["machine"]
    sc = case["sidecar"]
    keys = (params_mod.SIDECAR_KEYS_MECH[m] if case["current_controlled"]
            else params_mod.SIDECAR_KEYS[m])
    prm = {}
    for k in keys:
        if k == "Ns" and not sc.get("Ns", True):
            continue
        prm[k] = S.nom[k]
    rated = {k: (_sig(v) if k not in ("cos_phi", "eta") else round(float(v), 3))
             for k, v in S.rated.items()}
    out = dict(machine=m, parameters=prm, rated=rated)
    if not case["current_controlled"] and sc.get("converter", True):
        out["converter"] = dict(V_dc=float(S.vd["converter"]["V_dc"]),
                                f_pwm=float(S.vd["converter"]["f_pwm"]))
    if sc.get("encoder_cpr", True):
        out["sensors"] = dict(encoder_cpr=int(case["sensors"]["encoder_cpr"]))
    tk = sc.get("timing_keys") or []
    if tk:
        tv = dict(control_period=float(case["control_period"]),
                  voltage_ref_delay=float(case["voltage_ref_delay"]),
                  speed_filter_tau=float(case["sensors"]["speed_filter_tau"]),
                  current_filter_tau=float(case["sensors"]["current_filter_tau"]))
        out["timing"] = {k: tv[k] for k in ("control_period", "voltage_ref_delay",
                                            "speed_filter_tau", "current_filter_tau") if k in tk}
    return out


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return o


def truth(case: dict, S, data: dict, log_info: dict, cols: list[str], csv_name: str) -> dict:
    """Truth record of a generated case (everything the sidecar does not say)."""
    rep = dict(S.rep)
    Tw = data["T_winding"]
    Tw_end = data["x_end"][S.plant.I_TW]
    if "thermal_resistance" in case["effects"]:
        th = S.laws["thermal_resistance"]
        rep["thermal_resistance"] = dict(
            temperature_rise_K=float(Tw_end - Tw[0]),
            temperature_max_K=float(max(Tw.max(), Tw_end) - Tw[0]),
            target_rise_K=case["effects"]["thermal_resistance"]["target_rise_K"],
            alpha_per_K=th["alpha"], T_start_C=float(Tw[0]),
            network=dict((k, th[k]) for k in th if k not in ("alpha",)),
            sensor=("temp_stator: winding temperature through a first-order lag, tau "
                    f"{case['temp_sensor']['tau']:.3g} s, 0.1 K steps" if "temp_stator" in cols
                    else "none logged"),
            law=("R(T_w) = R_0 (1 + alpha (T_w - T_0)); two-node network winding -> stator iron"
                 " -> ambient, copper loss into the winding, iron loss into the iron"
                 + ("; IM: rotor-cage node -> iron, Rr(T_r) likewise" if S.machine == "induction"
                    else "")))
    eff_list = [dict(name=k, **_jsonable(rep[k])) for k in case["effects"]]
    sen = case["sensors"]
    timing = dict(
        control_period=S.Tc, voltage_ref_delay=S.d,
        voltage_ref_delay_note="control periods from a row's sample instant to the start of "
                               "application of that row's reference",
        encoder_latency_periods=float(sen["encoder_latency"]),
        encoder_latency_s=float(sen["encoder_latency"]) * S.Tc,
        speed_filter_tau=float(sen["speed_filter_tau"]),
        speed_filter="w_k = w_{k-1} + (1 - exp(-Tc/tau)) ((theta_k - theta_{k-1})/Tc - w_{k-1}), "
                     "theta the quantised encoder angle, at every control period",
        current_filter_tau=float(sen["current_filter_tau"]),
        logging=log_info,
        applied_voltage="va.. = average applied phase-to-neutral voltage over [t_k, t_k + Tc)",
    )
    adc = S.vd["adc"]
    lsb = 2 * adc["range"] / 2 ** adc["bits"]
    i_true = data["i_true"]
    stats = dict(
        i_peak_A=float(np.max(np.abs(i_true))), omega_true_max=float(np.max(np.abs(data["omega_true"]))),
        omega_ref_rms=float(np.sqrt(np.mean(data["omega_ref"] ** 2))),
        T_winding_start_C=float(Tw[0]), T_winding_end_C=float(Tw_end),
    )
    return _jsonable(dict(
        name=case["name"], csv=csv_name, machine=S.machine, variant=case["variant"],
        effect_names=list(case["effects"]), effects=eff_list,
        true=S.true, nominal=S.nom, rated=S.rated, timing=timing,
        sensors=dict(encoder_cpr=sen["encoder_cpr"], adc_lsb_A=lsb, adc_range_A=adc["range"],
                     noise_sigma_A=sen["noise_lsb"] * lsb,
                     n_current_sensors=1 if S.machine == "dc" else sen["n_current_sensors"],
                     theta0_rad=S.theta0),
        drive=dict(gains=S.g, V_max=S.V_max, substeps_per_half_period=S.n_sub, **case["drive"]),
        load_machine=dict(tau_s=S.tau_L, law="tau dT_L/dt = T_L* - T_L"),
        columns=cols, current_controlled=case["current_controlled"], stats=stats,
        conventions=dict(
            rated_I=("peak phase current (amplitude-invariant |i_dq|)" if S.machine == "pmsm"
                     else "rms phase current" if S.machine == "induction" else "armature current"),
            rated_V=("line-to-line rms" if S.machine != "dc" else "armature voltage"),
            park="amplitude-invariant, d on the magnet (PMSM) / the controller's rotor-flux "
                 "frame (IM)",
            id_iq=("logged id/iq are the drive's measured currents in the encoder frame "
                   "theta_e = p theta_enc (quantised, with the encoder's read latency)"),
            torque="positive torque accelerates +theta; positive load torque opposes it",
        ),
        case=case,
    ))


def write_all(case: dict, S, data: dict, out_dir: Path) -> Path:
    """Write ``<name>.csv``, ``<name>.yaml`` and ``truth/<name>.json``; return the CSV path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "truth").mkdir(exist_ok=True)
    idx, t_log, info = log_rows(case, data["t"], S.Tc, S.r_log)
    cols = columns(case)
    name = case["name"]
    csv = out_dir / f"{name}.csv"
    write_csv(csv, cols, data, t_log, idx)
    with open(out_dir / f"{name}.yaml", "w") as f:
        yaml.safe_dump(sidecar(case, S), f, sort_keys=False, default_flow_style=False)
    with open(out_dir / "truth" / f"{name}.json", "w") as f:
        json.dump(truth(case, S, data, info, cols, csv.name), f, indent=1)
    return csv
