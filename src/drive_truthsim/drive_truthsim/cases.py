"""Case descriptions of the truth simulator: random draws and completion of partial cases.

A case is a JSON-serialisable dict.  ``complete_case`` fills every missing key from the
case's own ``seed`` (every draw is always made, so a given key's value never depends on
which other keys were supplied); ``generate`` runs a completed case and writes the
recording.  Keys:

``name, seed, machine, variant, duration [s], control_period [s], voltage_ref_delay
[periods], current_controlled, effects {name: magnitudes}, profile (default|slow),
columns {currents: phase|dq|iq, applied_voltage, omega, temp}, logging {mode: decimated,
decimation} | {mode: irregular, mean_rate [Hz], jitter, drop, n_gaps, latency_s [lo, hi],
timestamp: host|drive}, sensors {encoder_cpr, encoder_latency [periods], speed_filter_tau
[s], current_filter_tau [s], noise_lsb, n_current_sensors}, drive {modulation: svpwm|spwm,
decoupling, angle_compensation, emf_feedforward, flux_ratio}, load_tau [s], temp_sensor
{tau [s]}, sidecar {timing_keys, encoder_cpr, converter, Ns}``.
"""

from __future__ import annotations

from copy import deepcopy
from pathlib import Path

import numpy as np

from . import effects as eff_mod
from . import params, recording, simulate

DELAYS = (0.0, 0.5, 1.0, 1.5)
TIMING_KEYS = ("control_period", "voltage_ref_delay", "speed_filter_tau", "current_filter_tau")
CPRS = (8192, 16384, 65536, 131072, 1048576)


def _r2(x):
    """Two significant digits (values a drive's parameter list would show)."""
    return float(f"{float(x):.2g}")


def _decimations(Tc):
    """Decimations giving a log rate of 2-5 kHz."""
    return [n for n in range(1, 17) if 2000.0 <= 1.0 / (n * Tc) <= 5000.0 + 1e-6]


def complete_case(case: dict) -> dict:
    """Fill every missing key of a (partial) case deterministically from its seed.

    Parameters
    ----------
    case : dict
        At least ``machine``; ``seed`` defaults to 0.  ``effects`` may be a list of names
        (magnitudes drawn) or a mapping (missing magnitudes drawn).

    Returns
    -------
    dict
        A new, complete, JSON-serialisable case.
    """
    c = deepcopy(case)
    m = c["machine"]
    if m not in params.VARIANTS_BY_MACHINE:
        raise ValueError(f"unknown machine {m!r}")
    seed = int(c.get("seed", 0))
    c["seed"] = seed
    rng = np.random.default_rng([seed, 20240611])

    def put(d, key, value):
        if key not in d:
            d[key] = value

    put(c, "name", f"case_{seed}_{m}")
    put(c, "variant", str(rng.choice(params.VARIANTS_BY_MACHINE[m])))
    put(c, "duration", 10.0)
    put(c, "control_period", 1e-4)
    put(c, "voltage_ref_delay", float(rng.choice(DELAYS)))
    put(c, "current_controlled", False)
    if c["voltage_ref_delay"] not in DELAYS:
        raise ValueError("voltage_ref_delay must be one of 0, 0.5, 1, 1.5")
    if c["current_controlled"] and m == "induction":
        raise ValueError("current-controlled cases are DC or PMSM")
    vd = params.variant_data(c["variant"])
    allowed = (eff_mod.EFFECTS_MECH if c["current_controlled"] else eff_mod.EFFECTS_VOLTAGE)[m]
    e_in = c.get("effects") or {}
    if isinstance(e_in, (list, tuple)):
        e_in = {k: {} for k in e_in}
    effs = {}
    for name in eff_mod.ALL_EFFECTS:          # fixed order: one draw per effect, always
        drawn = eff_mod.draw_effect(rng, name, m, vd)
        if name in e_in:
            if name not in allowed:
                raise ValueError(f"effect {name!r} does not apply to this {m} case")
            effs[name] = dict(drawn, **(e_in[name] or {}))
    unknown = set(e_in) - set(eff_mod.ALL_EFFECTS)
    if unknown:
        raise ValueError(f"unknown effects {sorted(unknown)}")
    c["effects"] = {k: effs[k] for k in e_in}
    put(c, "profile", "default")
    thermal_sensor = bool(c["effects"].get("thermal_resistance", {}).get("sensor", False))
    cols = c.setdefault("columns", {})
    put(cols, "currents", "phase")
    put(cols, "applied_voltage", False)
    put(cols, "omega", True)
    put(cols, "temp", thermal_sensor)
    if m != "pmsm" and cols["currents"] != "phase":
        raise ValueError("dq/iq current columns are PMSM only")
    sen = c.setdefault("sensors", {})
    cpr = int(rng.choice(CPRS))
    lat = round(float(rng.uniform(0.1, 0.6)), 2) if rng.random() < 0.5 else 0.0
    tau_w = _r2(rng.uniform(0.4e-3, 2.5e-3))
    tau_i = _r2(rng.uniform(5e-5, 3e-4)) if rng.random() < 0.3 else 0.0
    noise = _r2(rng.uniform(0.3, 1.5))
    nsens = int(rng.choice([2, 3]))
    put(sen, "encoder_cpr", cpr)
    put(sen, "encoder_latency", lat)
    put(sen, "speed_filter_tau", tau_w)
    put(sen, "current_filter_tau", tau_i)
    put(sen, "noise_lsb", noise)
    phase_c = any(c["effects"].get(k, {}).get("phase") == "c"
                  for k in ("current_sensor_gain", "current_sensor_offset"))
    put(sen, "n_current_sensors", 3 if phase_c else nsens)
    drv = c.setdefault("drive", {})
    mod = str(rng.choice(["svpwm", "svpwm", "spwm"]))
    dec, comp, emf = bool(rng.random() < 0.6), bool(rng.random() < 0.5), bool(rng.random() < 0.5)
    fr = float(rng.uniform(0.5, 0.7)) if "deep_bar" in c["effects"] else float(rng.uniform(0.8, 1.0))
    put(drv, "modulation", mod)
    put(drv, "decoupling", dec)
    put(drv, "angle_compensation", comp)
    put(drv, "emf_feedforward", emf)
    if m == "induction":
        put(drv, "flux_ratio", fr)
    decs = _decimations(c["control_period"]) or [1]
    lg_dec = dict(mode="decimated", decimation=int(rng.choice(decs)))
    lat_lo = float(rng.uniform(1e-4, 4e-4))
    lg_irr = dict(mode="irregular", mean_rate=float(rng.uniform(270.0, 440.0)),
                  jitter=float(rng.uniform(0.05, 0.3)), drop=float(rng.uniform(0.005, 0.05)),
                  n_gaps=int(rng.choice([1, 2])), latency_s=[lat_lo, lat_lo + float(rng.uniform(2e-4, 1e-3))],
                  timestamp=str(rng.choice(["host", "drive"])))
    lg = c.setdefault("logging", lg_dec)
    if lg.get("mode") == "irregular":
        for k, v in lg_irr.items():
            put(lg, k, v)
    else:
        for k, v in lg_dec.items():
            put(lg, k, v)
    put(c, "load_tau", _r2(rng.uniform(3e-4, 1.5e-3)))
    ts = _r2(rng.uniform(0.5, 2.0))
    if cols["temp"]:
        put(c, "temp_sensor", dict(tau=ts))
    sc = c.setdefault("sidecar", {})
    put(sc, "timing_keys", [])
    put(sc, "encoder_cpr", True)
    put(sc, "converter", True)
    put(sc, "Ns", True)
    return c


def draw_cases(n: int, seed: int, machines=("dc", "pmsm", "induction")) -> list[dict]:
    """Random case descriptions.

    About 20 % clean, 65 % one effect, 15 % two; voltage delay from {0, 0.5, 1, 1.5};
    about 15 % current-controlled (DC/PMSM; no voltages, mechanical effects only; PMSM ones
    log phase currents, ``id, iq`` or ``iq`` only); 15 % position-only (no ``omega_m``);
    15 % host-polled irregular logs; 10 % slow-speed; 10 % each at 8 and 16 kHz control;
    a third with a partial ``timing`` section in the sidecar.

    Parameters
    ----------
    n : int
        Number of cases.
    seed : int
        Seed of the draw.
    machines : tuple of str

    Returns
    -------
    list of dict
        Completed cases (``complete_case``).
    """
    rng = np.random.default_rng(seed)
    machines = tuple(machines)
    n_cc = sum(m in ("dc", "pmsm") for m in machines)
    p_cc = min(0.5, 0.15 * len(machines) / n_cc) if n_cc else 0.0
    out = []
    for i in range(n):
        m = str(machines[i % len(machines)]) if i < len(machines) else str(rng.choice(machines))
        cc = m in ("dc", "pmsm") and rng.random() < p_cc
        u = rng.random()
        k = 0 if u < 0.2 else 1 if u < 0.85 else 2
        pool = (eff_mod.EFFECTS_MECH if cc else eff_mod.EFFECTS_VOLTAGE)[m]
        effs = [str(e) for e in rng.choice(pool, size=k, replace=False)]
        cs = int(rng.integers(1, 2 ** 31 - 1))
        cur = "phase"
        if m == "pmsm":
            cur = (str(rng.choice(["phase", "dq", "iq"], p=[0.4, 0.3, 0.3])) if cc
                   else str(rng.choice(["phase", "dq"], p=[0.85, 0.15])))
        cols = dict(currents=cur, applied_voltage=bool(rng.random() < 0.4),
                    omega=bool(rng.random() >= 0.15))
        u = rng.random()
        Tc = 1e-4 if u < 0.8 else 1.25e-4 if u < 0.9 else 6.25e-5
        irr = rng.random() < 0.15
        slow = rng.random() < 0.10
        tk = []
        if rng.random() < 1 / 3:
            kk = int(rng.integers(1, len(TIMING_KEYS) + 1))
            tk = [str(x) for x in rng.choice(TIMING_KEYS, size=kk, replace=False)]
            tk = [x for x in TIMING_KEYS if x in tk]
        case = dict(name=f"tc{seed}_{i:03d}_{m}", seed=cs, machine=m, current_controlled=cc,
                    effects=effs, columns=cols, control_period=Tc,
                    voltage_ref_delay=float(rng.choice(DELAYS)),
                    profile="slow" if slow else "default",
                    sidecar=dict(timing_keys=tk, encoder_cpr=bool(rng.random() < 0.7),
                                 converter=bool(rng.random() < 0.85), Ns=bool(rng.random() < 0.7)))
        if irr:
            case["logging"] = dict(mode="irregular")
        out.append(complete_case(case))
    return out


def generate(case: dict, out_dir) -> Path:
    """Simulate a case and write ``<name>.csv``, ``<name>.yaml`` and ``truth/<name>.json``.

    Parameters
    ----------
    case : dict
        A (partial) case; completed with ``complete_case``.
    out_dir : str or pathlib.Path

    Returns
    -------
    pathlib.Path
        The CSV path.
    """
    c = complete_case(case)
    S = simulate.setup(c)
    data = simulate.run(S)
    return recording.write_all(c, S, data, Path(out_dir))
