"""Seed 001 §9.4 motion control on the PMSM rig (issue 6): named scenarios.

Registered into :mod:`drive_rig.scenarios` (imported at its end, the one registry of the
rig's experiments): the DC experiments ``dob_load_step``, ``instantaneous_speed`` and
``str_inertia_switch`` on seed 003's PMSM (``grcar_pmac``), with the FOC's current control
as the inner loop of the machine-agnostic motion cores (:mod:`drive_control.robust_motion`,
:mod:`drive_control.robust_motion_stage`), and the DOB fed by the instantaneous speed
observer on a low-resolution encoder (``speed_source``), on the PMSM
(``pmsm_dob_observer_speed``) and on the DC servo (``dob_observer_speed``).
"""

from __future__ import annotations

import json
import math

from drive_core.errors import ParameterError
from drive_core.machines import load_machine_with_overrides

from .scenarios import EXECUTABLES, NodeSpec, Scenario, _args, dob_load_step, pmsm_speed_step, scenario

CONTROLLERS = ("dob", "foc")


def _with_encoder(nodes: dict, encoder_cpr: int) -> dict:
    """``nodes`` with ``encoder_cpr`` counts/rev in every node's machine (0: the machine file's)."""
    if not encoder_cpr:
        return nodes
    if isinstance(encoder_cpr, bool) or not isinstance(encoder_cpr, int) or encoder_cpr < 4:
        raise ParameterError(f"encoder_cpr: an integer >= 4 counts/rev (0: the machine file's), got {encoder_cpr!r}")
    out = {}
    for name, n in nodes.items():
        if "machine" not in n.config:
            out[name] = n
            continue
        ovr = json.loads(n.config.get("machine_overrides") or "{}")
        ovr.setdefault("sensors", {})["encoder_cpr"] = encoder_cpr
        out[name] = NodeSpec(n.package, n.executable, n.stage, config={**n.config, "machine_overrides": json.dumps(ovr)})
    return out


def _motion_controller(dt: float, machine: str, kind: str, settings: dict, use_protection: bool = True) -> NodeSpec:
    return NodeSpec("drive_control", "robust_motion_controller",
                    EXECUTABLES[("drive_control", "robust_motion_controller")],
                    config={"dt": dt, "machine": machine, "controller": kind, "use_protection": use_protection,
                            "settings": json.dumps(settings)})


def _profiles(nodes: dict, speed_profile: dict, load_profile: dict) -> dict:
    nodes = dict(nodes)
    sc = nodes["scenario"]
    nodes["scenario"] = NodeSpec(sc.package, sc.executable, sc.stage,
                                 config={**sc.config, "speed_profile": json.dumps(speed_profile),
                                         "load_profile": json.dumps(load_profile)})
    return nodes


@scenario
def pmsm_dob_load_step(speed: float = 100.0, load: float = 5.0, t_load: float = 0.25, controller: str = "dob",
                       dob_feedback: bool = True, g: float = 2 * math.pi * 30.0, K_v: float = 120.0,
                       speed_source: str = "encoder", K: int = 10, encoder_cpr: int = 0,
                       harmonics: bool = True, cogging: bool = True, duration: float = 0.45,
                       dt: float = 1e-4, seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """Seed 001 Figs. 9-19..9-21 on the PMSM: load step under acceleration control with DOB feedback, over the FOC's current loop (-p dob_feedback=false, -p controller=foc, -p speed_source=observer).

    Speed ramped 0 -> ``speed`` over [0, 0.1] s, the DC load machine steps ``load`` N m on at
    ``t_load``. ``controller`` dob: the ``robust_motion_controller`` node on the PMSM (P speed
    controller ``K_v`` -> acceleration reference -> ``J_n/k_t`` + estimated disturbance
    ``T_dis/k_t`` = ``i_q*``, DOB cut-off ``g``) over the FOC's current PIs in torque mode;
    foc: the FOC's own PI speed cascade (the reference). ``speed_source`` observer feeds the
    DOB and the speed controller from the instantaneous speed observer (encoder angle read
    every ``K`` periods) instead of the encoder's 1 ms window speed; ``encoder_cpr`` (0: the
    machine file's 4096) sets a low-resolution encoder on every node.
    """
    if controller not in CONTROLLERS:
        raise ParameterError(f"scenario pmsm_dob_load_step: controller must be one of {', '.join(CONTROLLERS)}, "
                             f"got {controller!r}")
    if not 0.1 < t_load < duration - 0.02:
        raise ParameterError(f"scenario pmsm_dob_load_step: need 0.1 s (the end of the ramp) < t_load < duration - "
                             f"0.02 s, got t_load = {t_load!r}, duration = {duration!r}")
    args = _args()
    base = pmsm_speed_step(speed=speed, load=0.0, harmonics=harmonics, cogging=cogging, duration=duration,
                           dt=dt, seed=seed, machine=machine)
    nodes = _profiles(base.nodes, {"kind": "ramp", "t0": 0.0, "t1": 0.1, "v0": 0.0, "v1": speed},
                      {"kind": "step", "t0": t_load, "before": 0.0, "after": load})
    if controller == "dob":
        nodes["controller"] = _motion_controller(dt, machine, "dob", {"g": g, "K_v": K_v, "dob_feedback": dob_feedback,
                                                                      "speed_source": speed_source, "K": K})
    elif speed_source != "encoder":
        raise ParameterError("scenario pmsm_dob_load_step: speed_source observer needs controller dob")
    nodes = _with_encoder(nodes, encoder_cpr)
    what = ("FOC PI cascade" if controller == "foc" else
            f"acceleration control {'with' if dob_feedback else 'without'} DOB feedback (g = {g:.0f} rad/s"
            f"{', observer speed' if speed_source == 'observer' else ''})")
    cpr = encoder_cpr or load_machine_with_overrides(machine, "").sensors.encoder_cpr
    return Scenario(name="pmsm_dob_load_step",
                    title=f"PMSM load step {load:g} N m at {speed:g} rad/s, {what}, {cpr} counts/rev",
                    duration=duration, nodes=nodes, parameters=args,
                    analysis={"load_step": {"t0": t_load, "load": load, "speed": speed},
                              "dob": {"t0": t_load, "load": load},
                              "motion_noise": {"t0": t_load, "window": [max(0.15, t_load - 0.1), t_load],
                                               "window_after": [t_load + 0.08, duration], "K": K}})


@scenario
def pmsm_instantaneous_speed(speed: float = 100.0, load: float = 3.0, t_load: float = 0.25, K: int = 10,
                             encoder_cpr: int = 1024, duration: float = 0.4, dt: float = 1e-4, seed: int = 0,
                             machine: str = "grcar_pmac") -> Scenario:
    """Seed 001 Fig. 9-22 on the PMSM: instantaneous speed observer on a low-resolution encoder read every K periods, beside plain counting.

    The ``pmsm_dob_load_step`` node set with the FOC's PI cascade (``controller`` foc), the
    encoder at ``encoder_cpr`` counts/rev on every node and the ``instantaneous_speed_observer``
    node added (T2 = dt, T1 = K dt; torque current ``i_q`` at the encoder's electrical angle,
    ``k_t = 3/2 p psi_pm``). The analysis compares, in the constant-speed windows before and
    after the load step, the observer's speed with plain counting over one period and over T1.
    """
    args = _args()
    if not 0.12 < t_load < duration - 0.06:
        raise ParameterError(f"scenario pmsm_instantaneous_speed: need 0.12 s < t_load < duration - 0.06 s, got "
                             f"t_load = {t_load!r}, duration = {duration!r}")
    base = pmsm_dob_load_step(speed=speed, load=load, t_load=t_load, controller="foc", encoder_cpr=encoder_cpr,
                              duration=duration, dt=dt, seed=seed, machine=machine)
    nodes = dict(base.nodes)
    nodes["instantaneous_speed_observer"] = NodeSpec(
        "drive_estimators", "instantaneous_speed_observer",
        EXECUTABLES[("drive_estimators", "instantaneous_speed_observer")],
        config={"dt": dt, "machine": machine, "K": K})
    nodes = _with_encoder(nodes, encoder_cpr)
    return Scenario(name="pmsm_instantaneous_speed",
                    title=f"PMSM instantaneous speed observer, {encoder_cpr} counts/rev read every "
                          f"{K * dt * 1e3:g} ms, observer every {dt * 1e6:g} us",
                    duration=duration, nodes=nodes, parameters=args,
                    analysis={"instantaneous_speed": {"K": K, "windows": [
                        w for w in ([0.12, t_load], [t_load + 0.05, duration]) if w[1] - w[0] >= 0.01]}})


@scenario
def pmsm_str_inertia_switch(factor: float = 3.0, t_up: float = 1.0, t_down: float = 2.0, identify: bool = True,
                            coupling: str = "speed", low: float = 100.0, high: float = 150.0, period: float = 0.2,
                            load: float = 1.0, K: int = 50, M: int = 50, omega_s: float = 2 * math.pi * 10.0,
                            min_excitation: float = 20.0, identifier_form: str = "acceleration",
                            harmonics: bool = True, cogging: bool = True, duration: float = 3.0, dt: float = 1e-4,
                            seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """Seed 001 Fig. 9-24 on the PMSM: the plant's inertia switches J_n -> factor x J_n (t_up) -> J_n (t_down) under self-tuning speed control over the FOC's current loop.

    The PMSM plant's load side couples a flywheel of ``(factor - 1) J_n`` from ``t_up`` to
    ``t_down`` (``J_extra_profile``, as ``str_inertia_switch`` on the DC rig; ``coupling``
    speed or momentum). The ``robust_motion_controller`` node runs the STR (instantaneous
    speed observer, inertia identifier (9.48)-(9.53), pole-placement speed PI at ``omega_s``)
    with ``i_q* `` to the FOC's current PIs; T2 = ``dt``, T1 = ``K dt``, window ``M``;
    square-wave speed reference ``low``/``high`` with ``period``, constant ``load`` N m;
    ``identify`` false keeps the nominal gains. ``min_excitation`` [rad/s^2] is the identifier's
    least rms acceleration change for an update: the DC servo's 200 scaled to the PMSM's
    acceleration per ampere (``k_t/J_n`` 32 times smaller), rounded up to 20; with 200 a
    flywheel clutched in at rest (``coupling`` momentum) dead-locks the STR (docs/motion_observers.md).
    ``identifier_form`` acceleration (default) or torque: the least squares of (9.50) with the
    error in acceleration units (unbiased by the encoder's quantisation) or the seed's (9.52)
    in torque units (reads 3-7 % low here).
    """
    if not 0.0 < t_up < t_down:
        raise ParameterError(f"scenario pmsm_str_inertia_switch: need 0 < t_up < t_down, got {t_up!r}, {t_down!r}")
    if not factor >= 1.0:
        raise ParameterError(f"scenario pmsm_str_inertia_switch: factor must be >= 1 (a flywheel adds inertia), "
                             f"got {factor!r}")
    args = _args()
    base = pmsm_speed_step(speed=low, load=load, harmonics=harmonics, cogging=cogging, duration=duration, dt=dt,
                           seed=seed, machine=machine)
    t0 = 0.05
    nodes = _profiles(base.nodes, {"kind": "pulses", "t0": t0, "period": period, "width": period / 2,
                                   "low": low, "high": high},
                      {"kind": "constant", "value": load})
    J_n = load_machine_with_overrides(machine, "").parameters.J
    profile = {"kind": "steps", "points": [[0.0, 0.0], [t_up, (factor - 1.0) * J_n], [t_down, 0.0]]}
    plant = nodes["plant"]
    nodes["plant"] = NodeSpec(plant.package, plant.executable, plant.stage,
                              config={**plant.config, "J_extra_profile": json.dumps(profile),
                                      "J_extra_coupling": coupling})
    nodes["controller"] = _motion_controller(dt, machine, "str", {"K": K, "M": M, "identify": identify,
                                                                  "omega_s": omega_s,
                                                                  "min_excitation": min_excitation,
                                                                  "identifier_form": identifier_form})
    return Scenario(name="pmsm_str_inertia_switch",
                    title=f"PMSM self-tuning speed control, plant inertia J_n -> {factor:g} J_n -> J_n "
                          f"({'identified' if identify else 'fixed nominal gains'}), T1 = {K * dt * 1e3:g} ms, M = {M}",
                    duration=duration, nodes=nodes, parameters=args,
                    analysis={"str_switch": {"J_n": J_n, "factor": factor, "switches": [t_up, t_down],
                                             "t0": t0, "period": period, "low": low, "high": high}})


@scenario
def pmsm_dob_observer_speed(speed_source: str = "observer", encoder_cpr: int = 1024, K: int = 20,
                            g: float = 2 * math.pi * 30.0, K_v: float = 120.0, speed: float = 100.0,
                            load: float = 5.0, t_load: float = 0.25, duration: float = 0.45, dt: float = 1e-4,
                            seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """Seed 001 §9.4.2 on the PMSM: the DOB acceleration controller fed by the instantaneous speed observer on a 1024-count encoder (-p speed_source=encoder: on the encoder's 1 ms window speed).

    ``pmsm_dob_load_step`` with a low-resolution encoder (``encoder_cpr`` on every node) and
    the DOB and the P speed controller on the observer's speed every ``dt`` (encoder angle
    read every ``K dt``) or on the encoder's windowed speed (one quantum = 2 pi/(cpr 1 ms) =
    6.1 rad/s at 1024 counts). The analysis ``motion_noise`` gives the torque-current noise in
    steady state and the load step's dip on the speed counted over 5 ms.
    """
    args = _args()
    base = pmsm_dob_load_step(speed=speed, load=load, t_load=t_load, g=g, K_v=K_v, speed_source=speed_source,
                              K=K, encoder_cpr=encoder_cpr, duration=duration, dt=dt, seed=seed, machine=machine)
    src = (f"instantaneous speed observer (T1 = {K * dt * 1e3:g} ms)" if speed_source == "observer"
           else "encoder 1 ms window speed")
    return Scenario(name="pmsm_dob_observer_speed",
                    title=f"PMSM DOB acceleration control on the {src}, {encoder_cpr} counts/rev, g = {g:.0f} rad/s, "
                          f"load step {load:g} N m",
                    duration=duration, nodes=base.nodes, parameters=args, analysis=base.analysis)


@scenario
def dob_observer_speed(speed_source: str = "observer", encoder_cpr: int = 1024, K: int = 10,
                       g: float = 2 * math.pi * 100.0, K_v: float = 2 * math.pi * 30.0, speed: float = 150.0,
                       load: float = 1.0, t_load: float = 0.25, duration: float = 0.4, dt: float = 1e-4,
                       seed: int = 0, machine: str = "festo_emms_as_70") -> Scenario:
    """Seed 001 §9.4.2 on the DC servo: the DOB acceleration controller fed by the instantaneous speed observer on a 1024-count encoder (-p speed_source=encoder: on the encoder's 1 ms window speed).

    ``dob_load_step`` (P speed controller ``K_v`` -> acceleration reference -> ``J_n/K_tn``
    + DOB estimate, cut-off ``g``) with a low-resolution encoder (``encoder_cpr`` on every
    node) and the DOB and the speed controller on the observer's speed every ``dt`` (encoder
    angle read every ``K dt``, eqs. (9.41)-(9.47)) or on the encoder's windowed speed (one
    quantum = 2 pi/(cpr 1 ms) = 6.1 rad/s at 1024 counts). Speed ramped to ``speed`` over
    50 ms, ``load`` N m stepped on at ``t_load``. The analysis ``motion_noise`` gives the
    current-reference noise in steady state and the load step's dip on the speed counted over
    5 ms; the DC counterpart of ``pmsm_dob_observer_speed``.
    """
    args = _args()
    if speed_source not in ("encoder", "observer"):
        raise ParameterError(f"scenario dob_observer_speed: speed_source must be encoder or observer, "
                             f"got {speed_source!r}")
    if not 0.15 < t_load < duration - 0.05:
        raise ParameterError(f"scenario dob_observer_speed: need 0.15 s < t_load < duration - 0.05 s, got "
                             f"t_load = {t_load!r}, duration = {duration!r}")
    base = dob_load_step(speed=speed, load=load, t_load=t_load, g=g, K_v=K_v, duration=duration, dt=dt,
                         seed=seed, machine=machine)
    nodes = dict(base.nodes)
    c = nodes["controller"]
    settings = {**json.loads(c.config["settings"]), "speed_source": speed_source, "K": K}
    nodes["controller"] = NodeSpec(c.package, c.executable, c.stage,
                                   config={**c.config, "settings": json.dumps(settings)})
    nodes = _with_encoder(nodes, encoder_cpr)
    src = (f"instantaneous speed observer (T1 = {K * dt * 1e3:g} ms)" if speed_source == "observer"
           else "encoder 1 ms window speed")
    return Scenario(name="dob_observer_speed",
                    title=f"DC servo DOB acceleration control on the {src}, {encoder_cpr} counts/rev, "
                          f"g = {g:.0f} rad/s, load step {load:g} N m",
                    duration=duration, nodes=nodes, parameters=args,
                    analysis={"load_step": {"t0": t_load, "load": load, "speed": speed},
                              "dob": {"t0": t_load, "load": load},
                              "motion_noise": {"t0": t_load, "window": [max(0.1, t_load - 0.1), t_load],
                                               "window_after": [t_load + 0.08, duration], "K": K}})
