"""Findings of the seed 001 §9.4 motion-control experiments, from their recordings.

Registered into :data:`drive_rig.analysis._ANALYSES` (imported at the end of
:mod:`drive_rig.analysis`):

* ``dob`` (scenario ``dob_load_step``): the disturbance observer's estimate before and after
  the load step against the recorded torque balance, and the speed dip measured from the
  speed just before the step (so a loop that already droops before the step is judged by
  what the step itself does).
* ``str`` (scenario ``str_inertia``): the identified inertia (``speed_estimate.z``) against
  the plant's, when it stays within 5 %, and the overshoot of the last upward speed step.
* ``str_switch`` (scenario ``str_inertia_switch``): per inertia segment of the plant's flywheel
  schedule, when Ĵ is within 5 % of the plant's inertia after the switch, its largest error
  from 0.3 s on, and the overshoot of the segment's upward speed steps; writes the Fig. 9-24
  figure ``<bag>.inertia.png`` beside the bag.
* ``im_identification`` (scenario ``im_identification``, seed 001 §9.2.2): the T circuit the
  commissioning node published, against the plant's machine file.
* ``instantaneous_speed`` (scenario ``instantaneous_speed``): in constant-speed windows, the
  spread (standard deviation about a linear trend) of the observer's speed, of plain counting
  over one period and over ``T1`` (from the recorded encoder angle), and of the plant's
  windowed encoder speed.
"""

from __future__ import annotations

import numpy as np

from drive_core.machines import load_machine_with_overrides


def _mean(t, y, t0, t1) -> float:
    s = (t >= t0) & (t < t1)
    return float(np.mean(y[s]))


def drag_torque(spec, omega: float, plant_config: dict | None = None) -> float:
    """The plant's speed-dependent drag at ``omega`` [rad/s] > 0 [N m]: viscous ``B omega`` and
    Coulomb ``T_c`` friction, and on the PMSM the iron-loss drag of its thermal model
    (``k_h p + k_e p^2 omega``, magnets at the reference temperature; seed 003 eq. (19)) with
    the extras the plant ran with (:func:`drive_plant.pmsm_plant_stage.truth_extras` of the
    plant node's ``plant_config``)."""
    p = spec.parameters
    T = p.B * omega + p.T_coulomb
    if spec.machine == "pmsm":
        from drive_plant.pmsm_plant_stage import PMSMPlantStage, truth_extras

        th = truth_extras(PMSMPlantStage.resolve_config(plant_config or {})).thermal
        T += th.k_h * p.p + th.k_e * p.p ** 2 * omega
    return T


def _dob(scenario, rec, t, w, cfg, out):
    t0, load = cfg["t0"], cfg["load"]
    before_speed = _mean(t, w, t0 - 0.01, t0)
    dip = float(before_speed - np.min(w[t >= t0]))
    d = {"speed_before": before_speed, "dip_from_before": dip, "speed_end": _mean(t, w, t[-1] - 0.02, t[-1] + 1)}
    if rec.has("disturbance_estimate"):
        est = rec.topic("disturbance_estimate")
        plant = scenario.nodes["plant"].config
        spec = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", ""))
        T_before = _mean(est.t, est.torque_z, t0 - 0.05, t0)
        t_a = max(t0 + 0.03, est.t[-1] - 0.05)        # after the step's transient
        T_after = _mean(est.t, est.torque_z, t_a, est.t[-1] + 1)
        # the recorded torque balance (eq. (9.38) with the rig's friction): T_L + B w + T_c
        w_end = _mean(t, w, t_a, t[-1] + 1)
        w_bef = _mean(t, w, t0 - 0.05, t0)
        d.update(T_dis_before=T_before, T_dis_after=T_after,
                 friction_before=drag_torque(spec, w_bef, plant), expected_after=load + drag_torque(spec, w_end, plant))
        drag = "B w + T_c" + (" + iron-loss drag" if spec.machine == "pmsm" else "")
        out["lines"].append(
            f"disturbance observer: T_dis {T_before:.3f} N m before the step (friction {drag} = "
            f"{d['friction_before']:.3f} N m), {T_after:.3f} N m after (load + friction = "
            f"{d['expected_after']:.3f} N m)")
    out["lines"].append(f"speed {before_speed:.1f} rad/s before the step, dip {dip:.3g} rad/s below it, "
                        f"{d['speed_end']:.1f} rad/s at the end")
    out["metrics"]["dob"] = d


def torque_current_reference(scenario, rec):
    """``(t, i_ref)``: the controller's torque-current reference [A] (DC: ``current_reference.x``,
    PMSM: ``i_q*`` = ``current_reference.y``)."""
    cr = rec.topic("current_reference")
    plant = scenario.nodes["plant"].config
    pmsm = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).machine == "pmsm"
    return cr.t, (cr.y if pmsm else cr.x)


def counted_speed(shaft, T: float):
    """Speed [rad/s] counted from the recorded encoder angle over ``T`` [s], centred (the
    reference to judge a loop's speed on a low-resolution encoder: resolution
    ``2 pi/(cpr T)``, no lag)."""
    dt = float(np.median(np.diff(shaft.t)))
    n = max(1, int(round(T / dt)))
    w = np.full(len(shaft.t), np.nan)
    h = n // 2
    w[h:len(w) - (n - h)] = (shaft.position[n:] - shaft.position[:-n]) / (n * dt)
    return w


def _motion_noise(scenario, rec, t, w, cfg, out):
    """What the speed feedback does to a motion loop in steady state (the DOB on a
    low-resolution encoder, on its speed or on the instantaneous observer's): in the window
    ``window`` before the load step and ``window_after`` after it, the spread (standard
    deviation about a linear trend) of the torque-current reference and of the estimated
    disturbance, and of the speed counted over 10 ms (centred) from the recorded angle; and
    the load step's dip (at ``t0``) on the speed counted over 5 ms (centred: resolution
    ``2 pi/(cpr 5 ms)``, where the plant's 1 ms window speed is one quantum of
    ``2 pi/(cpr 1 ms)``) below its mean over the 20 ms before the step."""
    from drive_core.machines import load_machine_with_overrides as _load

    ti, i_ref = torque_current_reference(scenario, rec)
    shaft = rec.topic("shaft")
    w10 = counted_speed(shaft, 0.01)
    est = rec.topic("disturbance_estimate") if rec.has("disturbance_estimate") else None
    rows = {}
    for key in ("window", "window_after"):
        a, b = cfg[key]
        s = (ti >= a) & (ti < b)
        sw = (shaft.t >= a) & (shaft.t < b) & np.isfinite(w10)
        row = {"window": [a, b], "i_ref_spread": _detrended_std(ti[s], i_ref[s]),
               "speed_spread_10ms": _detrended_std(shaft.t[sw], w10[sw]),
               "speed_mean_10ms": float(np.mean(w10[sw]))}
        if est is not None:
            se = (est.t >= a) & (est.t < b)
            row["T_dis_spread"] = _detrended_std(est.t[se], est.torque_z[se])
        rows[key] = row
    plant = scenario.nodes["plant"].config
    cpr = _load(plant["machine"], plant.get("machine_overrides", "")).sensors.encoder_cpr
    t0 = cfg["t0"]
    w5 = counted_speed(shaft, 0.005)
    ok = np.isfinite(w5)
    before = float(np.mean(w5[ok & (shaft.t >= t0 - 0.02) & (shaft.t < t0)]))
    dip = before - float(np.min(w5[ok & (shaft.t >= t0)]))
    out["metrics"]["motion_noise"] = {"encoder_cpr": cpr, "dip_counted_5ms": dip, "speed_before_5ms": before, **rows}
    out["lines"].append(f"load step: dip {dip:.3g} rad/s on the speed counted over 5 ms (from {before:.2f} rad/s)")
    for key, row in rows.items():
        out["lines"].append(
            f"[{row['window'][0]:g}, {row['window'][1]:g}] s, {cpr} counts/rev: torque-current reference spread "
            f"{row['i_ref_spread']:.3g} A"
            + (f", T_dis spread {row['T_dis_spread']:.3g} N m" if "T_dis_spread" in row else "")
            + f", speed (counted over 10 ms) {row['speed_mean_10ms']:.2f} rad/s, spread {row['speed_spread_10ms']:.3g}")


def _detrended_std(t, y) -> float:
    if len(y) < 3:
        return float("nan")
    c = np.polyfit(t - t[0], y, 1)
    return float(np.std(y - np.polyval(c, t - t[0])))


def _instantaneous_speed(scenario, rec, t, w, cfg, out):
    if not rec.has("speed_estimate"):
        out["lines"].append("instantaneous speed: no speed_estimate in the recording")
        out["ok"] = False
        return
    K = int(cfg["K"])
    shaft = rec.topic("shaft")
    est = rec.topic("speed_estimate")
    th = shaft.position
    dt = float(np.median(np.diff(shaft.t)))
    count_T2 = np.concatenate([[np.nan], np.diff(th) / dt])
    idx = np.arange(len(th))
    count_T1 = np.full(len(th), np.nan)
    reads = idx[::K]
    held = np.concatenate([[np.nan], np.diff(th[reads]) / (K * dt)])
    for j, r in enumerate(reads):
        count_T1[r:r + K] = held[j]
    w_obs = np.interp(shaft.t, est.t, est.x)
    rows = []
    for a, b in cfg["windows"]:
        s = (shaft.t >= a) & (shaft.t < b) & np.isfinite(count_T1)
        tt = shaft.t[s]
        rows.append({"window": [a, b], "observer": _detrended_std(tt, w_obs[s]),
                     "count_T2": _detrended_std(tt, count_T2[s]),
                     "count_T1": _detrended_std(tt, count_T1[s]),
                     "encoder_window": _detrended_std(tt, shaft.velocity[s]),
                     "mean_observer": float(np.mean(w_obs[s])), "mean_count_T1": float(np.mean(count_T1[s]))})
    out["metrics"]["instantaneous_speed"] = {"K": K, "T1": K * dt, "T2": dt, "windows": rows}
    for r in rows:
        out["lines"].append(
            f"[{r['window'][0]:g}, {r['window'][1]:g}] s speed spread (std about the trend): observer every "
            f"{dt * 1e6:g} us {r['observer']:.3g} rad/s; counting over {dt * 1e6:g} us {r['count_T2']:.3g}; "
            f"counting over T1 = {K * dt * 1e3:g} ms (held) {r['count_T1']:.3g}; plant encoder window "
            f"{r['encoder_window']:.3g}; mean {r['mean_observer']:.2f} vs counted {r['mean_count_T1']:.2f} rad/s")


def _str(scenario, rec, t, w, cfg, out):
    if not rec.has("speed_estimate"):
        out["lines"].append("self-tuning: no speed_estimate in the recording")
        out["ok"] = False
        return
    est = rec.topic("speed_estimate")
    J_n, J_p = cfg["J_n"], cfg["J_plant"]
    err = np.abs(est.z / J_p - 1.0)
    outside = np.nonzero(err > 0.05)[0]
    t_within = float(est.t[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(est.t) else (
        float(est.t[0]) if not len(outside) else float("nan"))
    J_end = _mean(est.t, est.z, est.t[-1] - 0.1, est.t[-1] + 1)
    # overshoot of the last upward reference step (period/2 long) against its level
    ups = cfg["t0"] + cfg["period"] * np.arange(0, 1000)
    ups = ups[ups < t[-1] - cfg["period"] / 2]
    last = float(ups[-1]) if len(ups) else cfg["t0"]
    s = (t >= last) & (t < last + cfg["period"] / 2)
    overshoot = float(np.max(w[s]) - cfg["high"]) if np.any(s) else float("nan")
    out["metrics"]["str"] = {"J_n": J_n, "J_plant": J_p, "J_end": J_end, "t_within_5pc": t_within,
                             "overshoot_last_step": overshoot, "t_last_step": last}
    out["lines"].append(f"identified inertia {J_end:.4g} kg m^2 at the end (plant {J_p:.4g}, nominal {J_n:.4g}; "
                        f"{(J_end / J_p - 1) * 100:+.1f} %), within 5 % from t = {t_within:.3f} s; "
                        f"last upward step overshoots by {overshoot:.2f} rad/s")


def plant_inertia(scenario, t) -> np.ndarray:
    """The plant's inertia [kg m^2] over the periods starting at ``t`` [s], from the plant
    node's configuration (machine ``J`` plus its ``J_extra_profile`` flywheel)."""
    from drive_plant.load_machine import FlywheelCoupling

    plant = scenario.nodes["plant"].config
    J_m = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).parameters.J
    if not plant.get("J_extra_profile"):
        return np.full(len(t), J_m)
    fw = FlywheelCoupling(J_m, plant["J_extra_profile"], plant.get("J_extra_coupling", "speed"))
    return np.array([fw.inertia_at(float(x)) for x in t])


def _str_switch(scenario, rec, t, w, cfg, out):
    """Fig. 9-24 on the rig: per inertia segment, how fast and how well Ĵ follows the plant,
    and the overshoot of the segment's upward speed steps (after the identifier's window)."""
    if not rec.has("speed_estimate"):
        out["lines"].append("inertia switch: no speed_estimate in the recording")
        out["ok"] = False
        return
    est = rec.topic("speed_estimate")
    J_true = plant_inertia(scenario, est.t)
    edges = [0.0] + list(cfg["switches"]) + [float(est.t[-1]) + 1e-9]
    segments = []
    for a, b in zip(edges, edges[1:]):
        s = (est.t >= a) & (est.t < b)
        if not np.any(s):
            continue            # a switch after the end of the recording
        J_seg = float(J_true[s][-1])
        err = est.z[s] / J_seg - 1.0
        outside = np.nonzero(np.abs(err) > 0.05)[0]
        t_seg = est.t[s]
        t_within = (float(t_seg[0]) if not len(outside) else
                    float(t_seg[outside[-1] + 1]) if outside[-1] + 1 < len(t_seg) else float("nan"))
        late = s & (est.t >= a + 0.3)
        # time the estimate is half-way from the previous level to this one
        J_prev = float(J_true[s][0]) if a == 0.0 else float(J_true[est.t < a][-1])
        half = 0.5 * (J_prev + J_seg)
        cross = np.nonzero((est.z[s] - half) * np.sign(J_seg - J_prev) >= 0.0)[0] if J_seg != J_prev else []
        # upward reference steps whose half period lies in the second half of the segment
        ups = cfg["t0"] + cfg["period"] * np.arange(0, 1000)
        ups = ups[(ups >= a + 0.5 * (b - a)) & (ups + cfg["period"] / 2 <= min(b, t[-1]))]
        over = [float(np.max(w[(t >= u) & (t < u + cfg["period"] / 2)]) - cfg["high"]) for u in ups]
        segments.append({
            "t_start": a, "t_end": min(b, float(est.t[-1])), "J_plant": J_seg,
            "J_end": _mean(est.t, est.z, min(b, est.t[-1]) - 0.05, b),
            "t_within_5pc_after_switch": t_within - a,
            "max_error_from_0p3s": float(np.max(np.abs(est.z[late] / J_seg - 1.0))) if np.any(late) else float("nan"),
            "mean_ratio_from_0p3s": float(np.mean(est.z[late] / J_seg)) if np.any(late) else float("nan"),
            "t_half_after_switch": float(t_seg[cross[0]] - a) if len(cross) else float("nan"),
            "overshoot": float(max(over)) if over else float("nan")})
    out["metrics"]["str_switch"] = {"J_n": cfg["J_n"], "segments": segments}
    for j, g in enumerate(segments):
        when = (f"within 5 % {g['t_within_5pc_after_switch']:.3f} s after the switch" if j else
                f"within 5 % from t = {g['t_within_5pc_after_switch']:.3f} s")
        out["lines"].append(
            f"{g['t_start']:.2f}-{g['t_end']:.2f} s, plant {g['J_plant']:.4g} kg m^2: identified {g['J_end']:.4g} "
            f"({(g['J_end'] / g['J_plant'] - 1) * 100:+.1f} %) at the end, {when}, max error "
            f"{g['max_error_from_0p3s'] * 100:.1f} % (mean {(g['mean_ratio_from_0p3s'] - 1) * 100:+.1f} %) from 0.3 s on; "
            f"upward steps overshoot by {g['overshoot']:.2f} rad/s")
    path = getattr(rec, "path", None)
    if path is not None:
        from pathlib import Path

        png = Path(str(path) + ".inertia.png")
        plot_inertia_switch(recording_switch_run(scenario, rec), None, png,
                            title=f"{scenario.title} (rig recording)")
        out["lines"].append(f"Fig. 9-24 figure: {png.name}")


def recording_switch_run(scenario, rec) -> dict:
    """The arrays :func:`plot_inertia_switch` draws, from a ``str_inertia_switch`` recording
    (``omega`` is the plant's 1 ms encoder speed, ``omega_hat`` the observer's)."""
    est = rec.topic("speed_estimate")
    shaft = rec.topic("shaft")
    ref = rec.topic("speed_reference")
    n = min(len(est.t), len(shaft.t))
    return {"t": est.t[:n], "J_hat": est.z[:n], "J_true": plant_inertia(scenario, est.t[:n]),
            "omega": np.interp(est.t[:n], shaft.t, shaft.velocity), "omega_hat": est.x[:n],
            "omega_ref": np.interp(est.t[:n], ref.t, ref.velocity), "T_dis": est.y[:n]}


def _im_identification(scenario, rec, t, w, cfg, out):
    """Seed 001 Fig. 9-8 (scenario ``im_identification``): the T circuit the commissioning
    node published at the end (``im_identification``) against the plant's machine file.

    (Registered from this module because :mod:`drive_rig.analysis` imports its
    :func:`register`; it reads only the bag and the scenario.)"""
    from drive_control.identification_stage import CIRCUIT

    status = ([s[0] for s in rec.topic("im_identification").status if s]
              if rec.has("im_identification") else [])
    final = [s for s in status if s["values"].get("phase") == "done"]
    if not final:
        last = status[-1]["message"] if status else "nothing published"
        out["lines"].append(f"identification did not finish within {scenario.duration:.3g} s (last: {last}); "
                            f"lengthen duration")
        out["ok"] = False
        return
    v = final[-1]["values"]
    plant = scenario.nodes["plant"].config
    truth = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).parameters
    t_done = float(rec.topic("im_identification").t[[s["values"].get("phase") == "done" for s in status]][-1])
    rows, m = [], {"t_done": t_done, "identified": {}, "classical": {}, "truth": {}, "error": {},
                   "error_classical": {}}
    for k in CIRCUIT:
        x, xc, x0 = float(v[k]), float(v[f"{k}_classical"]), float(getattr(truth, k))
        m["identified"][k], m["classical"][k], m["truth"][k] = x, xc, x0
        m["error"][k], m["error_classical"][k] = x / x0 - 1.0, xc / x0 - 1.0
        unit = "ohm" if k.startswith("R") else "mH"
        f = 1.0 if unit == "ohm" else 1e3
        rows.append(f"| {k} [{unit}] | {x0 * f:.5g} | {x * f:.5g} | {(x / x0 - 1) * 100:+.2f} % | "
                    f"{xc * f:.5g} ({(xc / x0 - 1) * 100:+.1f} %) |")
    for key in ("slip_nl", "omega_m_nl", "omega_m_lr_max", "V_locked", "f_test", "f_locked", "R_dc"):
        m[key] = float(v[key])
    out["metrics"]["im_identification"] = m
    worst = max(CIRCUIT, key=lambda k: abs(m["error"][k]))
    out["lines"].append(
        f"identified T circuit after {t_done:.2f} s ({v['repeats']} periods of {v['n_per_period']} samples per AC "
        f"test): worst error {worst} {m['error'][worst] * 100:+.2f} % against the machine file; textbook "
        f"approximation Rr {m['error_classical']['Rr'] * 100:+.1f} %; no-load slip {m['slip_nl']:.2e}, rotor "
        f"speed during the locked-rotor test at most {m['omega_m_lr_max']:.3g} rad/s")
    out["table"] = "\n".join(["| parameter | machine file | identified | error | textbook approximation |",
                              "|---|---|---|---|---|"] + rows)


def register(analyses: dict) -> None:
    """Add this module's analyses to ``analyses`` (drive_rig.analysis._ANALYSES)."""
    analyses["dob"] = _dob
    analyses["motion_noise"] = _motion_noise
    analyses["instantaneous_speed"] = _instantaneous_speed
    analyses["str"] = _str
    analyses["str_switch"] = _str_switch
    analyses["im_identification"] = _im_identification
    from .speed_accuracy import register as _speed_accuracy   # seed 001 Fig. 9-16 under the IRFOC

    _speed_accuracy(analyses)


# -- the inertia switch of Fig. 9-24 on the DC motor core -----------------------------------
# The rig runs it as the scenario str_inertia_switch (the plant's flywheel schedule,
# drive_plant.load_machine.FlywheelCoupling); this core-level version runs the STR controller
# against the DC motor core directly, swapping in a core with the other inertia (continuing
# from the same state) at the switch instants, for the unit tests of the identifier.

def inertia_switch_run(duration: float = 3.0, switch: tuple[float, float] = (1.0, 2.0), factor: float = 3.0,
                       identify: bool = True, dt: float = 1e-4, K: int = 50, M: int = 50,
                       low: float = 100.0, high: float = 200.0, period: float = 0.2, load: float = 0.3,
                       machine: str = "festo_emms_as_70") -> dict:
    """STR speed control (seed 001 Fig. 9-23) while the inertia switches J_n -> factor J_n -> J_n.

    Parameters
    ----------
    duration : float
        Simulated time [s].
    switch : tuple of float
        The inertia is ``factor * J_n`` for ``switch[0] <= t < switch[1]`` [s].
    factor : float
        Inertia ratio (Fig. 9-24: 3).
    identify : bool
        False: fixed nominal gains (the identifier still runs).
    dt, K, M : float, int, int
        ``T2`` [s], ``T1 = K T2``, window (Fig. 9-24: 100 us, 50, 50).
    low, high, period, load : float
        Square-wave speed reference [rad/s] and its period [s] (from ``t = 0``), constant load [N m].

    Returns
    -------
    dict
        Arrays ``t`` [s], ``omega`` (true) and ``omega_hat`` (observer) [rad/s], ``omega_ref``,
        ``J_hat``, ``J_true`` [kg m^2], ``T_dis`` (observer) [N m].
    """
    import dataclasses
    import math

    from drive_control.robust_motion import SelfTuningSpeedController
    from drive_core.machines import load_machine
    from drive_plant.dc_motor import DCMotor, default_substeps
    from drive_plant.sensors import IncrementalEncoder

    spec = load_machine(machine)
    p = spec.parameters
    enc = IncrementalEncoder(spec.sensors, dt)
    motor = DCMotor(p)
    ctrl = SelfTuningSpeedController(p, dt, K=K, M=M, angle_resolution=2 * math.pi / spec.sensors.encoder_cpr,
                                     identify=identify)
    ns = default_substeps(p, dt)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    keys = ("omega", "omega_hat", "omega_ref", "J_hat", "J_true", "T_dis")
    out = {k: np.empty(n) for k in keys}
    J_now = p.J
    i_max, V_dc = 2.0 * spec.rated.I, spec.converter.V_dc
    for k in range(n):
        J_k = factor * p.J if switch[0] <= t[k] < switch[1] else p.J
        if J_k != J_now:
            motor = DCMotor(dataclasses.replace(p, J=J_k), *motor.state)
            J_now = J_k
        theta, _ = enc.sample(motor.theta_m)
        ref = high if (t[k] % period) < period / 2 else low
        u = ctrl.step_values(ref, theta, motor.i_a, i_max, V_dc)
        out["omega"][k], out["omega_hat"][k], out["omega_ref"][k] = motor.omega_m, ctrl.omega_hat, ref
        out["J_hat"][k], out["J_true"][k], out["T_dis"][k] = ctrl.J_hat, J_now, ctrl.observer.T_dis
        motor.advance(dt, u.v_ref, load, substeps=ns)
    out["t"] = t
    return out


def plot_inertia_switch(run: dict, run_fixed: dict | None, out_png, title: str | None = None):
    """Fig. 9-24: J_hat against the truth, speed, T_dis (a core run or
    :func:`recording_switch_run` of a recording)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = run["t"]
    fig, ax = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    ax[0].plot(t, run["J_true"] * 1e6, "k--", lw=1, label="plant inertia")
    ax[0].plot(t, run["J_hat"] * 1e6, label="identified (9.53), M = 50, T1 = 5 ms")
    ax[0].set_ylabel("J [kg m^2 x 1e-6]")
    ax[1].plot(t, run["omega_ref"], color="gray", lw=0.8, label="reference")
    if run_fixed is not None:
        ax[1].plot(t, run_fixed["omega"], color="tab:red", lw=0.8, alpha=0.8, label="fixed nominal gains")
    ax[1].plot(t, run["omega"], label="self-tuning (Fig. 9-23)")
    ax[1].set_ylabel("speed [rad/s]")
    ax[2].plot(t, run["T_dis"], label="observer T_dis (9.46)")
    ax[2].set_ylabel("T_dis [N m]")
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="upper right")
    fig.suptitle(title or "Inertia identification and STR, J_n -> 3 J_n -> J_n (seed 001 Fig. 9-24; DC motor core)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(Path(out_png), dpi=80)
    plt.close(fig)
    return Path(out_png)


def plot_dob_comparison(recs: dict, out_png, t_load: float = 0.15, title: str | None = None,
                        xlim: tuple = (-100, 150)):
    """Speed around the load step for the recordings ``recs`` ({label: Recording}) and the
    DOB estimate of the first one that has it."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    for label, rec in recs.items():
        sh = rec.topic("shaft")
        ax[0].plot((sh.t - t_load) * 1e3, sh.velocity, label=label)
    for rec in recs.values():
        if rec.has("disturbance_estimate"):
            d = rec.topic("disturbance_estimate")
            ax[1].plot((d.t - t_load) * 1e3, d.torque_z, label="DOB estimate T_dis (9.40)")
            lc = rec.topic("load_torque_command")
            ax[1].plot((lc.t - t_load) * 1e3, lc.torque_z, "--", label="load machine command")
            break
    ax[0].set_ylabel("speed [rad/s]")
    ax[1].set_ylabel("torque [N m]")
    ax[1].set_xlabel("time after the load step [ms]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_xlim(*xlim)
    fig.suptitle(title or "Load step 1.5 N m at 200 rad/s: disturbance-observer feedback (seed 001 Figs. 9-19..9-21)")
    fig.tight_layout()
    fig.savefig(Path(out_png), dpi=80)
    plt.close(fig)
    return Path(out_png)


def iso_core_run(K: int = 10, cpr: int = 1024, duration: float = 0.5, v_a: float = 150.0, load: float = 1.0,
                 t_load: float = 0.3, pole: float = 0.6, dt: float = 1e-4, model_friction: bool = True,
                 machine: str = "festo_emms_as_70") -> dict:
    """The instantaneous speed observer on the DC plant core, with the true speed at hand.

    Open-loop armature voltage ``v_a`` [V], load step ``load`` [N m] at ``t_load`` [s], encoder
    ``cpr`` counts/rev; observer every ``dt`` (T2), encoder read every ``K dt`` (T1).

    Returns
    -------
    dict
        Arrays ``t`` [s], ``omega`` (true), ``omega_hat`` (observer), ``count_T2`` (angle
        difference over one period), ``count_T1`` (over T1, held until the next read-out) [rad/s].
    """
    import math

    from drive_core.machines import load_machine_with_overrides
    from drive_estimators.instantaneous_speed_observer import InstantaneousSpeedObserver, count_speed
    from drive_plant.dc_plant import DCDrivePlant

    spec = load_machine_with_overrides(machine, {"sensors": {"encoder_cpr": cpr}})
    p = spec.parameters
    plant = DCDrivePlant(spec, dt)
    obs = InstantaneousSpeedObserver(p.J, p.Kt, dt, K, pole, 2 * math.pi / cpr,
                                     B_n=p.B if model_friction else 0.0)
    n = int(round(duration / dt))
    out = {k: np.full(n, np.nan) for k in ("omega", "omega_hat", "count_T2", "count_T1")}
    th_prev = th_T1 = None
    held = np.nan
    for k in range(n):
        m = plant.measure()
        out["omega"][k] = plant.truth().omega_m
        out["omega_hat"][k] = obs.step(m.i_a, m.theta_m)
        if th_prev is not None:
            out["count_T2"][k] = count_speed(m.theta_m, th_prev, dt)
        if k % K == 0:
            if th_T1 is not None:
                held = count_speed(m.theta_m, th_T1, K * dt)
            th_T1 = m.theta_m
        out["count_T1"][k] = held
        th_prev = m.theta_m
        plant.step(v_a, load if k * dt >= t_load else 0.0)
    out["t"] = np.arange(n) * dt
    return out


def plot_instantaneous_speed(rec, out_png, K: int, window=(0.15, 0.19), core: dict | None = None,
                             title: str | None = None, subtitle: str | None = None):
    """Observer speed every T2 against counting over T2 and over T1: (top) from the
    recording of the ``instantaneous_speed`` scenario, (bottom, with ``core``) the core run of
    :func:`iso_core_run` with the true speed."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sh, est = rec.topic("shaft"), rec.topic("speed_estimate")
    dt = float(np.median(np.diff(sh.t)))
    c2 = np.concatenate([[np.nan], np.diff(sh.position) / dt])
    reads = np.arange(len(sh.t))[::K]
    held = np.concatenate([[np.nan], np.diff(sh.position[reads]) / (K * dt)])
    c1 = np.repeat(held, K)[:len(sh.t)]
    s = (sh.t >= window[0]) & (sh.t < window[1])
    fig, axes = plt.subplots(2 if core else 1, 1, figsize=(10, 7 if core else 4), squeeze=False)
    ax = axes[0, 0]
    ax.step(sh.t[s] * 1e3, c2[s], where="post", color="0.7", lw=0.8, label=f"counting over T2 = {dt * 1e6:g} us")
    ax.step(sh.t[s] * 1e3, c1[s], where="post", color="tab:orange", label=f"counting over T1 = {K * dt * 1e3:g} ms (held)")
    ax.plot(sh.t[s] * 1e3, sh.velocity[s], color="tab:green", lw=1, label="plant encoder speed (1 ms window)")
    se = (est.t >= window[0]) & (est.t < window[1])
    ax.plot(est.t[se] * 1e3, est.x[se], color="tab:blue", lw=1.5, label="instantaneous speed observer, every T2")
    mid = float(np.nanmean(c1[s]))
    ax.set_ylim(mid - 40, mid + 40)
    ax.set_title(subtitle or "rig recording (instantaneous_speed scenario, speed loop on the 1 ms encoder speed)",
                 fontsize=9)
    if core:
        ax2 = axes[1, 0]
        t = core["t"]
        s2 = (t >= 0.29) & (t < 0.34)
        ax2.step(t[s2] * 1e3, core["count_T2"][s2], where="post", color="0.7", lw=0.8, label="counting over T2")
        ax2.step(t[s2] * 1e3, core["count_T1"][s2], where="post", color="tab:orange", label="counting over T1 (held)")
        ax2.plot(t[s2] * 1e3, core["omega_hat"][s2], color="tab:blue", lw=1.5, label="observer")
        ax2.plot(t[s2] * 1e3, core["omega"][s2], "k--", lw=1, label="true speed")
        m2 = float(np.nanmean(core["omega"][s2]))
        ax2.set_ylim(m2 - 40, m2 + 40)
        ax2.set_title("plant core, open loop 150 V, 1 N m load step at 300 ms (true speed known)", fontsize=9)
    for a in axes[:, 0]:
        a.set_xlabel("time [ms]")
        a.set_ylabel("speed [rad/s]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="upper right")
    fig.suptitle(title or "Low-resolution encoder (1024 counts/rev): observer (9.41)-(9.47) vs plain counting")
    fig.tight_layout()
    fig.savefig(Path(out_png), dpi=80)
    plt.close(fig)
    return Path(out_png)


def plot_observer_tradeoff(points: list, traces: dict, out_png, t_load: float = 0.25, title: str | None = None):
    """The DOB on the observer's speed against the DOB on the encoder's (a low-resolution encoder):
    (left, when ``points`` is not empty) the load step's dip against the steady torque-current
    noise of each run in ``points`` (dicts with ``label``, ``source``, ``g``, ``K``, ``dip``,
    ``noise``); (right) the torque-current reference (:func:`torque_current_reference`) and the
    5 ms counted speed of the recordings ``traces`` ({label: (scenario, Recording)})."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if points:
        fig, (ax, bx, cx) = plt.subplots(1, 3, figsize=(14, 4.2))
    else:
        fig, (bx, cx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for src, mk in (("encoder", "s-"), ("observer", "o-")) if points else ():
        for K in sorted({p["K"] for p in points if p["source"] == src}):
            ps = sorted((p for p in points if p["source"] == src and p["K"] == K), key=lambda p: p["g"])
            lab = "encoder 1 ms window speed" if src == "encoder" else f"observer speed, T1 = {K * 0.1:g} ms"
            ax.plot([p["noise"] for p in ps], [p["dip"] for p in ps], mk, label=lab)
            for p in ps:
                ax.annotate(f"g={p['g']:.0f}", (p["noise"], p["dip"]), fontsize=6, xytext=(3, 3),
                            textcoords="offset points")
    if points:
        ax.set_xlabel("torque-current reference spread in steady state [A]")
        ax.set_ylabel("load-step dip (speed counted over 5 ms) [rad/s]")
        ax.set_title("dip against torque noise (lower left is better)", fontsize=9)
    for label, (sc, rec) in traces.items():
        ti, i_ref = torque_current_reference(sc, rec)
        s = (ti >= t_load - 0.05) & (ti < t_load + 0.1)
        bx.plot((ti[s] - t_load) * 1e3, i_ref[s], lw=0.7, label=label)
        sh = rec.topic("shaft")
        w5 = counted_speed(sh, 0.005)
        s = (sh.t >= t_load - 0.05) & (sh.t < t_load + 0.1)
        cx.plot((sh.t[s] - t_load) * 1e3, w5[s], lw=1, label=label)
    bx.set_ylabel("torque-current reference (i_q* / i_a*) [A]")
    cx.set_ylabel("speed counted over 5 ms [rad/s]")
    for a in (bx, cx):
        a.set_xlabel("time after the load step [ms]")
    for a in ((ax, bx, cx) if points else (bx, cx)):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(title or "PMSM, 1024 counts/rev: DOB acceleration control on the instantaneous speed observer's "
                          "speed vs the encoder's (seed 001 §9.4.2)", fontsize=10)
    fig.tight_layout()
    fig.savefig(Path(out_png), dpi=80)
    plt.close(fig)
    return Path(out_png)


_G30 = 2.0 * np.pi * 30.0   # the DOB cut-off of pmsm_dob_observer_speed [rad/s]


def observer_tradeoff_runs(tmp, encoder_g=(20.0, 60.0, _G30, 377.0),
                           observer=((20, 60.0), (20, _G30), (20, 377.0), (50, _G30), (50, 754.0))) -> list:
    """Composed ``pmsm_dob_observer_speed`` runs: the encoder's speed at the cut-offs ``encoder_g``
    [rad/s] and the observer's at the ``(K, g)`` pairs; their dip [rad/s] (speed counted over
    5 ms) and steady torque-current noise [A] (analysis ``motion_noise``)."""
    from . import scenarios
    from .analysis import analyse
    from .experiment import run_composed

    points = []
    cases = [("encoder", 10, g) for g in encoder_g] + [("observer", K, g) for K, g in observer]
    for src, K, g in cases:
        sc = scenarios.make("pmsm_dob_observer_speed", speed_source=src, K=K, g=float(g))
        bag = tmp / f"pmsm_dob_observer_speed-{src}-{K}-{g:.0f}"
        run_composed(sc, bag)
        m = analyse(sc, bag)["metrics"]["motion_noise"]
        points.append({"source": src, "K": K, "g": float(g), "dip": m["dip_counted_5ms"],
                       "noise": m["window"]["i_ref_spread"], "scenario": sc, "bag": bag,
                       "T_dis_noise": m["window"].get("T_dis_spread")})
    return points


def write_pmsm_figures(out_dir) -> list:
    """Run the PMSM motion experiments composed and write their figures into ``out_dir``."""
    import math

    from . import scenarios
    from .bagio import read_bag
    from .experiment import run_composed

    out_dir, tmp = _figure_dirs(out_dir, "motion_pmsm_figures_")
    recs = {}
    for label, params in (("acceleration control with DOB feedback", {}),
                          ("the same loop without DOB feedback", {"dob_feedback": False}),
                          ("FOC PI cascade (the same speed bandwidth)", {"controller": "foc"})):
        bag = tmp / f"pmsm_dob_load_step-{len(recs)}"
        run_composed(scenarios.make("pmsm_dob_load_step", **params), bag)
        recs[label] = read_bag(bag)
    sc_iso = scenarios.make("pmsm_instantaneous_speed")
    run_composed(sc_iso, tmp / "pmsm_iso")
    files = [plot_dob_comparison(recs, out_dir / "motion_pmsm_dob_load_step.png",
                                 t_load=scenarios.parameters("pmsm_dob_load_step")["t_load"],
                                 title="PMSM (grcar_pmac), load step 5 N m at 100 rad/s over the FOC's current loop: "
                                       "DOB feedback (seed 001 Figs. 9-19..9-21)"),
             plot_instantaneous_speed(read_bag(tmp / "pmsm_iso"), out_dir / "motion_pmsm_instantaneous_speed.png",
                                      K=scenarios.parameters("pmsm_instantaneous_speed")["K"],
                                      window=(0.15, 0.19),
                                      title="PMSM, 1024 counts/rev: observer (9.41)-(9.47) vs plain counting",
                                      subtitle="rig recording (pmsm_instantaneous_speed, FOC on the 1 ms encoder speed)")]
    files.append(plot_inertia_switch(*_switch_recordings(tmp, "pmsm_str_inertia_switch"),
                                     out_dir / "motion_pmsm_inertia_switch.png",
                                     title="PMSM: inertia identification and STR over the FOC's current loop, "
                                           "J_n -> 3 J_n -> J_n (seed 001 Fig. 9-24; pmsm_str_inertia_switch)"))
    points = observer_tradeoff_runs(tmp)
    pick = {"encoder speed, g = 60 rad/s": ("encoder", 10, 60.0),
            f"observer speed (T1 = 2 ms), g = {2 * math.pi * 30:.0f} rad/s": ("observer", 20, 2 * math.pi * 30)}
    traces = {}
    for label, key in pick.items():
        p = next(q for q in points if (q["source"], q["K"]) == key[:2] and abs(q["g"] - key[2]) < 1e-9)
        traces[label] = (p["scenario"], read_bag(p["bag"]))
    files.append(plot_observer_tradeoff(points, traces, out_dir / "motion_pmsm_dob_observer.png"))
    return files


def write_figures(out_dir) -> list:
    """Run the motion experiments composed and write the docs' figures into ``out_dir``."""
    from . import scenarios
    from .bagio import read_bag
    from .experiment import run_composed

    out_dir, tmp = _figure_dirs(out_dir, "motion_figures_")
    recs = {}
    for label, name, params in (("acceleration control with DOB feedback", "dob_load_step", {}),
                                ("the same loop without DOB feedback", "dob_load_step", {"dob_feedback": False}),
                                ("rig's PI cascade (load_step)", "load_step", {}),
                                ("iso", "instantaneous_speed", {})):
        bag = tmp / f"{name}-{len(recs)}"
        run_composed(scenarios.make(name, **params), bag)
        recs[label] = read_bag(bag)
    iso = recs.pop("iso")
    files = [plot_dob_comparison(recs, out_dir / "motion_dob_load_step.png"),
             plot_instantaneous_speed(iso, out_dir / "motion_instantaneous_speed.png",
                                      K=scenarios.parameters("instantaneous_speed")["K"], core=iso_core_run()),
             plot_inertia_switch(*_switch_recordings(tmp), out_dir / "motion_inertia_switch.png",
                                 title="Inertia identification and STR, J_n -> 3 J_n -> J_n "
                                       "(seed 001 Fig. 9-24; rig recording, str_inertia_switch)")]
    traces = {}
    for src in ("encoder", "observer"):
        sc = scenarios.make("dob_observer_speed", speed_source=src)
        bag = tmp / f"dob_observer_speed-{src}"
        run_composed(sc, bag)
        traces[f"{src} speed" + (" (T1 = 1 ms)" if src == "observer" else " (1 ms window)")] = (sc, read_bag(bag))
    files.append(plot_observer_tradeoff(
        [], traces, out_dir / "motion_dob_observer.png",
        t_load=scenarios.parameters("dob_observer_speed")["t_load"],
        title="DC servo, 1024 counts/rev, g = 2 pi 100 rad/s: the DOB on the instantaneous speed observer's "
              "speed vs the encoder's"))
    return files


def _figure_dirs(out_dir, prefix: str) -> tuple:
    """``(out_dir, tmp)``: the figures' directory (created) and a fresh one for the bags."""
    import tempfile
    from pathlib import Path

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir, Path(tempfile.mkdtemp(prefix=prefix))


def _switch_recordings(tmp, name: str = "str_inertia_switch") -> tuple:
    """The recordings of the inertia-switch scenario ``name`` (``str_inertia_switch`` or
    ``pmsm_str_inertia_switch``), self-tuned and with fixed gains, as plot arrays."""
    from . import scenarios
    from .bagio import read_bag
    from .experiment import run_composed

    runs = []
    for identify in (True, False):
        sc = scenarios.make(name, identify=identify)
        bag = tmp / f"{name}-{identify}"
        run_composed(sc, bag)
        runs.append(recording_switch_run(sc, read_bag(bag)))
    return runs[0], runs[1]


if __name__ == "__main__":   # python -m drive_rig.motion_analysis OUT_DIR [dc|pmsm]
    import sys

    out = sys.argv[1] if len(sys.argv) > 1 else "."
    which = sys.argv[2] if len(sys.argv) > 2 else "dc"
    for f in (write_pmsm_figures(out) if which == "pmsm" else write_figures(out)):
        print(f)
