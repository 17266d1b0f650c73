"""Experiments as named, parameterised scenarios: the one source of truth of a run.

A scenario says which nodes run with which parameters; the graph launcher turns it into
processes and a parameter file, the composed runner into stages. Each is made by a
factory whose keyword arguments are the experiment's parameters (``rig run NAME -p
speed=300``), with defaults that reproduce the documented experiment.
"""

from __future__ import annotations

import inspect
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable

from drive_core.errors import ParameterError
from drive_core.machines import load_machine_with_overrides

RPM = 2 * math.pi / 60


@dataclass(frozen=True)
class NodeSpec:
    """One node of a run: where its executable lives, its stage class and parameters."""

    package: str
    executable: str
    stage: str            # "module:Class" of the stage, imported on demand
    config: dict

    def stage_class(self):
        import importlib

        mod, _, cls = self.stage.partition(":")
        return getattr(importlib.import_module(mod), cls)


# every node executable of the rig and the stage it hosts
EXECUTABLES = {
    ("drive_plant", "dc_plant"): "drive_plant.dc_plant_stage:DCPlantStage",
    ("drive_plant", "im_plant"): "drive_plant.im_plant_stage:IMPlantStage",
    ("drive_plant", "pmsm_plant"): "drive_plant.pmsm_plant_stage:PMSMPlantStage",
    ("drive_control", "pmsm_foc_controller"): "drive_control.pmsm_foc_stage:PMSMFOCStage",
    ("drive_estimators", "pmsm_flux_estimator"):
        "drive_estimators.pmsm_flux_estimator_stage:PMSMFluxEstimatorStage",
    ("drive_control", "dc_controller"): "drive_control.dc_controller_stage:DCControllerStage",
    ("drive_control", "irfoc_controller"): "drive_control.irfoc_stage:IRFOCStage",
    ("drive_estimators", "load_torque_observer"):
        "drive_estimators.load_torque_observer_stage:LoadTorqueObserverStage",
    ("drive_protection", "supervisor"): "drive_protection.supervisor_stage:SupervisorStage",
    ("drive_rig", "scenario"): "drive_rig.scenario_stage:ScenarioStage",
    ("drive_estimators", "im_observer"): "drive_estimators.im_observer_stage:IMObserverStage",
    ("drive_control", "robust_motion_controller"): "drive_control.robust_motion_stage:RobustMotionStage",
    ("drive_control", "im_identification"): "drive_control.identification_stage:IdentificationStage",
    ("drive_estimators", "instantaneous_speed_observer"):
        "drive_estimators.instantaneous_speed_observer_stage:InstantaneousSpeedObserverStage",
    ("drive_estimators", "brushless_identifier"):
        "drive_estimators.brushless_identifier_stage:BrushlessIdentifierStage",
    ("drive_estimators", "brushless_sensorless"):
        "drive_estimators.brushless_sensorless_stage:BrushlessSensorlessStage",
}

# the DC rig's nodes by name
STAGES = {
    "plant": ("drive_plant", "dc_plant", "drive_plant.dc_plant_stage:DCPlantStage"),
    "controller": ("drive_control", "dc_controller", "drive_control.dc_controller_stage:DCControllerStage"),
    "load_torque_observer": ("drive_estimators", "load_torque_observer",
                             "drive_estimators.load_torque_observer_stage:LoadTorqueObserverStage"),
    "supervisor": ("drive_protection", "supervisor", "drive_protection.supervisor_stage:SupervisorStage"),
    "scenario": ("drive_rig", "scenario", "drive_rig.scenario_stage:ScenarioStage"),
}


@dataclass(frozen=True)
class Scenario:
    """A complete experiment: nodes and parameters, duration, analysis."""

    name: str
    title: str
    duration: float
    nodes: dict[str, NodeSpec]
    parameters: dict = field(default_factory=dict)   # the factory arguments used
    analysis: dict = field(default_factory=dict)     # what to compute from the recording
    #: composed runs record every periodic topic at every N-th period only (event topics such
    #: as protection_status always); 1 records everything (drive_rig.composed.DecimatedSink)
    record_every: int = 1

    def stages(self):
        """Instantiate every node's stage (the composed run)."""
        return [spec.stage_class()(spec.config) for spec in self.nodes.values()]

    def describe(self) -> dict:
        """The experiment description stored in every bag of this scenario."""
        from drive_rig import __version__

        plant = self.nodes["plant"].config
        spec = load_machine_with_overrides(plant.get("machine", "festo_emms_as_70"),
                                           plant.get("machine_overrides", ""))
        return {
            "scenario": self.name,
            "title": self.title,
            "parameters": self.parameters,
            "duration": self.duration,
            "dt": plant.get("dt"),
            "seed": plant.get("seed", 0),
            "machine": spec.to_mapping(),
            "nodes": {name: {"package": n.package, "executable": n.executable, "parameters": n.config}
                      for name, n in self.nodes.items()},
            "analysis": self.analysis,
            "record_every": self.record_every,
            "project_version": __version__,
        }


_REGISTRY: dict[str, Callable[..., Scenario]] = {}


def scenario(fn: Callable[..., Scenario]) -> Callable[..., Scenario]:
    _REGISTRY[fn.__name__] = fn
    return fn


def names() -> list[str]:
    return sorted(_REGISTRY)


def doc(name: str) -> str:
    return (inspect.getdoc(_REGISTRY[name]) or "").split("\n")[0]


def parameters(name: str) -> dict[str, Any]:
    sig = inspect.signature(_REGISTRY[name])
    return {p.name: p.default for p in sig.parameters.values()}


def make(name: str, **params) -> Scenario:
    """Build scenario ``name`` with ``params`` overriding its defaults."""
    if name not in _REGISTRY:
        raise ParameterError(f"unknown scenario {name!r}; known: {', '.join(names())}")
    known = parameters(name)
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ParameterError(f"scenario {name}: unknown parameter(s) {', '.join(unknown)}; "
                             f"known: {', '.join(f'{k}={v!r}' for k, v in known.items())}")
    coerced = {}
    for k, v in params.items():
        default = known[k]
        if isinstance(v, str) and not isinstance(default, str):
            try:
                v = json.loads(v)
            except json.JSONDecodeError:
                raise ParameterError(f"scenario {name}: {k}={v!r} is not a {type(default).__name__}") from None
        if isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if default is not None and type(v) is not type(default):
            raise ParameterError(f"scenario {name}: {k} must be {type(default).__name__}, got {v!r}")
        coerced[k] = v
    return _REGISTRY[name](**coerced)


def _dc_rig(name: str, title: str, *, duration: float, dt: float, seed: int, machine: str,
            speed_profile: dict, load_profile: dict, load_speed_gain: dict | None = None,
            controller: str = "cascade",
            gains: dict | None = None, voltage_profile: dict | None = None,
            plant_overrides: dict | None = None, nominal_overrides: dict | None = None,
            supervisor: dict | None = None, protection: bool = True, estimator: bool = True,
            parameters: dict | None = None, analysis: dict | None = None) -> Scenario:
    """Assemble the DC rig's nodes (plant, controller, supervisor, observer, scenario)."""
    common = {"dt": dt}
    plant_ovr = json.dumps(plant_overrides) if plant_overrides else ""
    nominal_ovr = json.dumps(nominal_overrides) if nominal_overrides else ""
    cfg = {
        "plant": {**common, "machine": machine, "machine_overrides": plant_ovr, "seed": seed,
                  "use_protection": protection, "use_load": True},
        "controller": {**common, "machine": machine, "machine_overrides": nominal_ovr,
                       "controller": controller, "gains": json.dumps(gains or {}),
                       "voltage_profile": json.dumps(voltage_profile) if voltage_profile else "",
                       "use_protection": protection},
        "scenario": {**common, "speed_profile": json.dumps(speed_profile),
                     "load_profile": json.dumps(load_profile),
                     "load_speed_gain": json.dumps(load_speed_gain or {"kind": "constant", "value": 0.0})},
    }
    if protection:
        cfg["supervisor"] = {**common, "machine": machine, "machine_overrides": plant_ovr,
                             **(supervisor or {})}
    if estimator:
        cfg["load_torque_observer"] = {**common, "machine": machine, "machine_overrides": nominal_ovr}
    nodes = {n: NodeSpec(*STAGES[n], config=c) for n, c in cfg.items()}
    return Scenario(name=name, title=title, duration=duration, nodes=nodes,
                    parameters=parameters or {}, analysis=analysis or {})


def _args() -> dict:
    frame = inspect.currentframe().f_back
    info = inspect.getargvalues(frame)
    return {a: info.locals[a] for a in info.args}


# -- the experiments -------------------------------------------------------------------

@scenario
def im_observers(speed: float = 1000 * RPM, load: float = 3.0, Rr_factor: float = 1.0,
                 design: str = "skew", W: float = 3.0, adapt_Rr: bool = False,
                 adapt_Rr_from: float = 0.0, speed_source: str = "simulated_motor",
                 prbs_amplitude: float = 0.0, prbs_period: float = 0.02, prbs_seed: int = 1,
                 ideal_rotor: bool = False,
                 duration: float = 1.5, dt: float = 2e-4, seed: int = 0,
                 machine: str = "aeg_eam90sy4") -> Scenario:
    """Seed 001's IM observers beside seed 000's sensorless IRFOC: Gopinath flux observer and MRAS speed.

    The IM rig of ``im_speed_step`` (speed ramp 0.2 -> 0.5 s to ``speed``, ``load`` N m on
    the dynamo) with an ``im_observer`` node: the minimum-order rotor-flux observer (9.10)-
    (9.15) on the measured speed and the voltage-model-reference MRAS (9.26), which uses
    no speed, both on the recorded currents and applied voltages. ``Rr_factor`` is their
    rotor resistance over the machine file's (``1/1.3``: the plant's rotor 30 % above the
    observers', the seed's epsilon = 0.3). ``speed_source`` = ``mras`` closes the IRFOC's
    speed loop on the MRAS estimate (lag 1; seed 001 Fig. 9-15) instead of the simulated
    motor's; ``prbs_amplitude`` [A] > 0 adds a PRBS switching every ``prbs_period`` s
    (``prbs_seed``) to the d-axis current reference: the persistent excitation (9.27)-(9.31)
    that ``adapt_Rr`` (from ``adapt_Rr_from`` s on) needs. ``ideal_rotor`` takes the plant's
    thermal and deep-bar models off (and the IRFOC's estimator with them) so the true rotor
    resistance is the machine file's constant, the reference for the adapted Rr.
    """
    ctrl = {"speed_source": speed_source}
    if prbs_amplitude:
        ctrl.update(prbs_amplitude=prbs_amplitude, prbs_period=prbs_period, prbs_seed=prbs_seed)
    sc = _im_rig("im_observers", f"IM observers (seed 001): {design} W = {W:g}, Rr x {Rr_factor:g}, "
                 f"{speed / RPM:g} r/min, {load:g} N m",
                 duration=duration, dt=dt, seed=seed, machine=machine,
                 speed_profile={"kind": "ramp", "t0": 0.2, "t1": 0.5, "v0": 0.0, "v1": speed},
                 load_profile={"kind": "constant", "value": load}, controller_extra=ctrl,
                 **({"thermal": False, "deep_bar": False, "estimator": "none"} if ideal_rotor else {}),
                 parameters=_args(), analysis={"im_observers": {"t_settled": 0.8, "speed": speed}})
    nodes = dict(sc.nodes)
    nodes["im_observer"] = NodeSpec("drive_estimators", "im_observer",
                                    EXECUTABLES[("drive_estimators", "im_observer")],
                                    config={"dt": dt, "machine": machine, "Rr_factor": Rr_factor,
                                            "design": design, "W": W, "adapt_Rr": adapt_Rr,
                                            "adapt_Rr_from": adapt_Rr_from})
    return Scenario(name=sc.name, title=sc.title, duration=sc.duration, nodes=nodes,
                    parameters=sc.parameters, analysis=sc.analysis)


@scenario
def speed_step(speed: float = 200.0, t_step: float = 0.02, load: float = 0.0,
               duration: float = 0.3, dt: float = 1e-4, seed: int = 0,
               machine: str = "festo_emms_as_70") -> Scenario:
    """Speed step from standstill under the cascaded speed/current PI (the default experiment)."""
    return _dc_rig("speed_step", f"Speed step 0 -> {speed:g} rad/s at {t_step:g} s",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "step", "t0": t_step, "before": 0.0, "after": speed},
                   load_profile={"kind": "constant", "value": load},
                   parameters=_args(), analysis={"step": {"signal": "speed", "t0": t_step,
                                                           "initial": 0.0, "final": speed}})


@scenario
def speed_ramp(speed: float = 300.0, t0: float = 0.02, t1: float = 0.22, load: float = 0.0,
               duration: float = 0.35, dt: float = 1e-4, seed: int = 0,
               machine: str = "festo_emms_as_70") -> Scenario:
    """Speed ramp 0 -> speed between t0 and t1 (tracking error reported)."""
    return _dc_rig("speed_ramp", f"Speed ramp 0 -> {speed:g} rad/s over [{t0:g}, {t1:g}] s",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "ramp", "t0": t0, "t1": t1, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": load},
                   parameters=_args(), analysis={"tracking": {"t0": t0, "t1": t1}})


@scenario
def load_step(speed: float = 200.0, load: float = 1.5, t_load: float = 0.15,
              duration: float = 0.35, dt: float = 1e-4, seed: int = 0,
              machine: str = "festo_emms_as_70") -> Scenario:
    """Load-torque step at constant speed: speed dip, recovery and the observer's estimate."""
    return _dc_rig("load_step", f"Load step 0 -> {load:g} N m at {t_load:g} s, {speed:g} rad/s",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "ramp", "t0": 0.0, "t1": 0.05, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "step", "t0": t_load, "before": 0.0, "after": load},
                   parameters=_args(), analysis={"load_step": {"t0": t_load, "load": load, "speed": speed}})


@scenario
def dob_load_step(speed: float = 200.0, load: float = 1.5, t_load: float = 0.15,
                  dob_feedback: bool = True, g: float = 2 * math.pi * 200.0, K_v: float = 2 * math.pi * 30.0,
                  duration: float = 0.35, dt: float = 1e-4, seed: int = 0,
                  machine: str = "festo_emms_as_70") -> Scenario:
    """Seed 001 Figs. 9-19..9-21: load step under acceleration control with disturbance-observer feedback (-p dob_feedback=false: without).

    The load_step experiment with the controller node replaced by
    ``robust_motion_controller`` (P speed controller ``K_v`` -> acceleration reference ->
    ``J_n/K_tn`` + estimated disturbance ``T_dis/K_tn``, DOB cut-off ``g``).
    """
    base = load_step(speed=speed, load=load, t_load=t_load, duration=duration, dt=dt, seed=seed,
                     machine=machine)
    nodes = dict(base.nodes)
    ctrl = nodes["controller"].config
    nodes["controller"] = NodeSpec(
        "drive_control", "robust_motion_controller",
        EXECUTABLES[("drive_control", "robust_motion_controller")],
        config={"dt": dt, "machine": ctrl["machine"], "machine_overrides": ctrl["machine_overrides"],
                "controller": "dob", "use_protection": ctrl["use_protection"],
                "settings": json.dumps({"g": g, "K_v": K_v, "dob_feedback": dob_feedback})})
    return Scenario(name="dob_load_step",
                    title=f"Load step {load:g} N m at {speed:g} rad/s, acceleration control "
                          f"{'with' if dob_feedback else 'without'} DOB feedback (g = {g:.0f} rad/s)",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"load_step": {"t0": t_load, "load": load, "speed": speed},
                              "dob": {"t0": t_load, "load": load}})


@scenario
def instantaneous_speed(speed: float = 150.0, load: float = 1.0, t_load: float = 0.25, K: int = 10,
                        encoder_cpr: int = 1024, duration: float = 0.4, dt: float = 1e-4, seed: int = 0,
                        machine: str = "festo_emms_as_70") -> Scenario:
    """Seed 001 Fig. 9-22: instantaneous speed observer on a low-resolution encoder read every K periods, beside plain counting.

    The load_step node set with the encoder at ``encoder_cpr`` counts/rev and the
    ``instantaneous_speed_observer`` node added (T2 = dt, T1 = K dt). The analysis compares,
    in the constant-speed windows before and after the load step, the observer's speed with
    plain counting over one period and over T1 from the recorded encoder angle.
    """
    base = load_step(speed=speed, load=load, t_load=t_load, duration=duration, dt=dt, seed=seed,
                     machine=machine)
    nodes = dict(base.nodes)
    sensors = {"sensors": {"encoder_cpr": encoder_cpr}}
    for name in ("plant", "supervisor", "controller", "load_torque_observer"):
        n = nodes[name]
        ovr = json.loads(n.config.get("machine_overrides") or "{}")
        ovr.setdefault("sensors", {}).update(sensors["sensors"])
        nodes[name] = NodeSpec(n.package, n.executable, n.stage,
                               config={**n.config, "machine_overrides": json.dumps(ovr)})
    nodes["instantaneous_speed_observer"] = NodeSpec(
        "drive_estimators", "instantaneous_speed_observer",
        EXECUTABLES[("drive_estimators", "instantaneous_speed_observer")],
        config={"dt": dt, "machine": machine, "machine_overrides": json.dumps(sensors), "K": K})
    return Scenario(name="instantaneous_speed",
                    title=f"Instantaneous speed observer, {encoder_cpr} counts/rev read every "
                          f"{K * dt * 1e3:g} ms, observer every {dt * 1e6:g} us",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"instantaneous_speed": {"K": K, "windows": [
                        w for w in ([0.1, t_load], [t_load + 0.05, duration]) if w[1] - w[0] >= 0.01]}})


@scenario
def str_inertia(inertia_factor: float = 3.0, low: float = 100.0, high: float = 200.0, period: float = 0.2,
                load: float = 0.3, K: int = 50, M: int = 50, identify: bool = True, duration: float = 1.0,
                dt: float = 1e-4, seed: int = 0, machine: str = "festo_emms_as_70") -> Scenario:
    """Seed 001 Figs. 9-23/9-24: self-tuning speed control identifies a plant inertia of inertia_factor x J_n (T2 = dt, T1 = K dt, window M).

    The plant's inertia is ``inertia_factor`` times the nominal one the controller starts
    from (a constant override; the switch during a run is ``str_inertia_switch``); the speed reference is a square wave between ``low`` and
    ``high`` (the excitation the identifier needs), under a constant ``load``. With
    ``identify`` false the controller keeps the nominal gains (the comparison).
    """
    J_n = load_machine_with_overrides(machine, "").parameters.J
    base = _dc_rig("str_inertia", "", duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "pulses", "t0": 0.05, "period": period, "width": period / 2,
                                  "low": low, "high": high},
                   load_profile={"kind": "constant", "value": load},
                   plant_overrides={"parameters": {"J": inertia_factor * J_n}})
    nodes = dict(base.nodes)
    ctrl = nodes["controller"].config
    nodes["controller"] = NodeSpec(
        "drive_control", "robust_motion_controller",
        EXECUTABLES[("drive_control", "robust_motion_controller")],
        config={"dt": dt, "machine": machine, "machine_overrides": ctrl["machine_overrides"],
                "controller": "str", "use_protection": ctrl["use_protection"],
                "settings": json.dumps({"K": K, "M": M, "identify": identify})})
    return Scenario(name="str_inertia",
                    title=f"Self-tuning speed control, plant inertia {inertia_factor:g} J_n "
                          f"({'identified' if identify else 'fixed nominal gains'}), T1 = {K * dt * 1e3:g} ms, M = {M}",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"str": {"J_n": J_n, "J_plant": inertia_factor * J_n, "t0": 0.05, "period": period,
                                      "high": high}})


@scenario
def str_inertia_switch(factor: float = 3.0, t_up: float = 1.0, t_down: float = 2.0, identify: bool = True,
                       coupling: str = "speed", low: float = 100.0, high: float = 200.0, period: float = 0.2,
                       load: float = 0.3, K: int = 50, M: int = 50, duration: float = 3.0, dt: float = 1e-4,
                       seed: int = 0, machine: str = "festo_emms_as_70") -> Scenario:
    """Seed 001 Fig. 9-24: the plant's inertia switches J_n -> factor x J_n (at t_up) -> J_n (at t_down) under self-tuning speed control.

    The DC plant's load side couples a flywheel of ``(factor - 1) J_n`` from ``t_up`` to
    ``t_down`` (``J_extra_profile``; ``coupling`` speed: synchronised, the speed is
    continuous; momentum: a flywheel at rest, angular momentum conserved). Otherwise
    ``str_inertia`` with a J_n plant: T2 = ``dt``, T1 = ``K dt``, window ``M``, square-wave
    speed reference, constant ``load``; ``identify`` false keeps the nominal gains.
    """
    if not 0.0 < t_up < t_down:
        raise ParameterError(f"scenario str_inertia_switch: need 0 < t_up < t_down, got {t_up!r}, {t_down!r}")
    if not factor >= 1.0:
        raise ParameterError(f"scenario str_inertia_switch: factor must be >= 1 (a flywheel adds inertia), "
                             f"got {factor!r}")
    base = str_inertia(inertia_factor=1.0, low=low, high=high, period=period, load=load, K=K, M=M,
                       identify=identify, duration=duration, dt=dt, seed=seed, machine=machine)
    J_n = base.analysis["str"]["J_n"]
    profile = {"kind": "steps", "points": [[0.0, 0.0], [t_up, (factor - 1.0) * J_n], [t_down, 0.0]]}
    nodes = dict(base.nodes)
    plant = nodes["plant"]
    nodes["plant"] = NodeSpec(plant.package, plant.executable, plant.stage,
                              config={**plant.config, "J_extra_profile": json.dumps(profile),
                                      "J_extra_coupling": coupling})
    return Scenario(name="str_inertia_switch",
                    title=f"Self-tuning speed control, plant inertia J_n -> {factor:g} J_n -> J_n "
                          f"({'identified' if identify else 'fixed nominal gains'}), T1 = {K * dt * 1e3:g} ms, M = {M}",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"str_switch": {"J_n": J_n, "factor": factor, "switches": [t_up, t_down],
                                             "t0": 0.05, "period": period, "low": low, "high": high}})


@scenario
def seed_open_loop_step(voltage: float = 360.0, t_step: float = 0.01, duration: float = 0.3,
                        dt: float = 1e-4, seed: int = 0,
                        machine: str = "festo_emms_as_70_seed") -> Scenario:
    """Seed 002 open-loop step: rated voltage on the armature, speed response vs eq. (3)."""
    return _dc_rig("seed_open_loop_step", f"Open-loop {voltage:g} V step ({machine})",
                   duration=duration, dt=dt, seed=seed, machine=machine, controller="open_loop",
                   voltage_profile={"kind": "step", "t0": t_step, "before": 0.0, "after": voltage},
                   speed_profile={"kind": "constant", "value": 0.0},
                   load_profile={"kind": "constant", "value": 0.0},
                   # the seed simulates the bare machine: no current limit, ADC range for the inrush
                   plant_overrides={"sensors": {"adc_range": 100.0}}, protection=False,
                   parameters=_args(),
                   analysis={"step": {"signal": "speed", "t0": t_step, "initial": 0.0},
                             "seed002": {"kind": "open", "input": voltage,
                                         "claimed": {"rise_time": 0.09, "settling_time": 0.25}}})


@scenario
def seed_closed_loop_step(speed: float = 429.35, t_step: float = 0.01, duration: float = 0.3,
                          dt: float = 1e-4, seed: int = 0,
                          machine: str = "festo_emms_as_70_seed") -> Scenario:
    """Seed 002 closed-loop step under its PID speed loop, vs eq. (3) with the same PID."""
    return _dc_rig("seed_closed_loop_step", f"Closed-loop PID step to {speed:g} rad/s ({machine})",
                   duration=duration, dt=dt, seed=seed, machine=machine, controller="pid",
                   speed_profile={"kind": "step", "t0": t_step, "before": 0.0, "after": speed},
                   load_profile={"kind": "constant", "value": 0.0},
                   # the rig's own encoder (4096 counts, 1 ms speed window): the seed PID is
                   # designed with that lag in the loop (drive_control.dc_cascade.seed_pid_gains)
                   plant_overrides={"sensors": {"adc_range": 100.0}}, protection=False,
                   parameters=_args(),
                   analysis={"step": {"signal": "speed", "t0": t_step, "initial": 0.0, "final": speed},
                             "seed002": {"kind": "closed", "input": speed,
                                         "claimed": {"rise_time": 0.025, "settling_time": 0.05,
                                                     "overshoot": 5.0}}})


@scenario
def overload(speed: float = 300.0, load: float = 3.0, t_load: float = 0.1,
             energy_meter: bool = True, duration: float = 1.5, dt: float = 1e-4, seed: int = 0,
             machine: str = "festo_emms_as_70") -> Scenario:
    """Overload above rated torque (seed 000 Fig. 9): energy meter vs plain limiter at rated current.

    The load is the seed's dynamo on a resistor bank, switched in at ``t_load``: a torque
    proportional to speed, ``load`` N m at the target speed. With the plain limiter the
    drive settles where the rated torque balances the load, below the target; with the
    energy meter the transient current reaches the target, then the meter trips, the
    current is limited to rated and the speed falls back to the same balance.
    """
    return _dc_rig("overload", f"Overload {load:g} N m at {speed:g} rad/s "
                   f"({'energy meter' if energy_meter else 'plain limiter'})",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "ramp", "t0": 0.0, "t1": 0.05, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": 0.0},
                   load_speed_gain={"kind": "step", "t0": t_load, "before": 0.0, "after": load / speed},
                   supervisor={"energy_meter": energy_meter}, parameters=_args(),
                   analysis={"protection": {"t_load": t_load}})


@scenario
def repeated_overload(speed: float = 300.0, load: float = 3.0, base_load: float = 0.5,
                      period: float = 0.4, width: float = 0.25, duration: float = 3.0,
                      dt: float = 1e-4, seed: int = 0, machine: str = "festo_emms_as_70") -> Scenario:
    """Repeated short overloads (resistor bank switched in and out), each below the meter's threshold: it still trips."""
    return _dc_rig("repeated_overload", f"Repeated {width:g} s overloads of {load:g} N m every {period:g} s",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "ramp", "t0": 0.0, "t1": 0.05, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": 0.0},
                   load_speed_gain={"kind": "pulses", "t0": 0.1, "period": period, "width": width,
                                    "low": base_load / speed, "high": load / speed},
                   parameters=_args(), analysis={"protection": {"t_load": 0.1}})


# -- the induction-motor rig of seed 000 (issue 3) -----------------------------------------

def _im_rig(name: str, title: str, *, duration: float, dt: float, seed: int, machine: str,
            speed_profile: dict, load_profile: dict, load_speed_gain: dict | None = None,
            estimator: str = "global", energy_meter: bool = True, thermal: bool = True,
            deep_bar: bool = True, gains: dict | None = None, plant_extra: dict | None = None,
            controller_extra: dict | None = None, parameters: dict | None = None,
            analysis: dict | None = None, record_every: int = 1) -> Scenario:
    """Assemble the IM rig: plant (IM + inverter + dynamo), sensorless IRFOC, supervisor, scenario."""
    common = {"dt": dt}
    ctrl = {**common, "machine": machine, "estimator": estimator, **(controller_extra or {})}
    if gains:
        ctrl["gains"] = json.dumps(gains)
    cfg = {
        "plant": ("drive_plant", "im_plant",
                  {**common, "machine": machine, "seed": seed, "thermal": thermal, "deep_bar": deep_bar,
                   **(plant_extra or {})}),
        "controller": ("drive_control", "irfoc_controller", ctrl),
        "supervisor": ("drive_protection", "supervisor",
                       {**common, "machine": machine, "energy_meter": energy_meter}),
        "scenario": ("drive_rig", "scenario",
                     {**common, "speed_profile": json.dumps(speed_profile),
                      "load_profile": json.dumps(load_profile),
                      "load_speed_gain": json.dumps(load_speed_gain or {"kind": "constant", "value": 0.0})}),
    }
    nodes = {n: NodeSpec(pkg, exe, EXECUTABLES[(pkg, exe)], config=c) for n, (pkg, exe, c) in cfg.items()}
    return Scenario(name=name, title=title, duration=duration, nodes=nodes,
                    parameters=parameters or {}, analysis=analysis or {}, record_every=record_every)


@scenario
def im_identification(repeats: int = 20, n_per_period: int = 167, f_test: float = 50.0, f_locked: float = 0.0,
                      t_ramp: float = 0.5, t_settle_noload: float = 0.5, t_settle_locked: float = 1.0,
                      t_dc_check: float = 0.1, t_dc_record: float = 0.05, dc_tolerance: float = 1e-3,
                      dead_time: float = 2e-6, V_device: float = 1.0, deep_bar: bool = True,
                      thermal: bool = False, duration: float = 0.0, seed: int = 0,
                      machine: str = "aeg_eam90sy4") -> Scenario:
    """Seed 001 Fig. 9-8: the drive identifies its induction motor's T circuit (DC, single-phase locked-rotor and no-load tests) as a commissioning routine.

    The ``im_identification`` node takes the controller's place (no IRFOC): it drives the
    plant through ``voltage_command`` and reads ``phase_currents``, ``phase_voltages`` and the
    encoder angle; ``n_per_period`` samples per period of ``f_test`` set the rig's period,
    ``repeats`` periods are averaged per AC test (the seed: 167 and 120), ``f_locked`` > 0
    runs the locked-rotor test at that frequency. The plant's inverter has ``dead_time`` [s]
    and ``V_device`` [V] on. ``duration`` 0 gives the sequence's length with the DC tests
    settling within 1.5 s (or 15 check windows) each and the V/f ramp back to standstill (the
    analysis says so if the identification did not finish).
    """
    dt = round(1e9 / (f_test * n_per_period)) * 1e-9
    settings = {"repeats": repeats, "n_per_period": n_per_period, "f_test": f_test, "t_ramp": t_ramp,
                "t_settle_noload": t_settle_noload, "t_settle_locked": t_settle_locked,
                "t_dc_check": t_dc_check, "t_dc_record": t_dc_record, "dc_tolerance": dc_tolerance}
    if f_locked > 0.0:
        settings["f_locked"] = f_locked
    if duration <= 0.0:
        f_lr = f_locked if f_locked > 0.0 else f_test
        duration = (2 * max(1.5, 15 * t_dc_check) + (3 + repeats) / f_lr + t_settle_locked
                    + 2 * t_ramp + t_settle_noload + repeats / f_test + 0.1)
    # a whole number of the rig's (integer-ns) periods: the graph's plant stops at the first
    # t_k >= duration, the composed run after round(duration / dt) periods
    dt_ns = round(dt * 1e9)
    duration = math.ceil(round(duration * 1e9) / dt_ns) * dt_ns * 1e-9
    # the machine file's YAML reader takes 2e-6 for a string: write the numbers in full
    overrides = f'{{"converter": {{"dead_time": {dead_time:.12f}, "V_device": {V_device:.12f}}}}}'
    base = _im_rig("im_identification", "", duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "constant", "value": 0.0},
                   load_profile={"kind": "constant", "value": 0.0},
                   deep_bar=deep_bar, thermal=thermal, plant_extra={"machine_overrides": overrides})
    nodes = dict(base.nodes)
    nodes["controller"] = NodeSpec("drive_control", "im_identification",
                                   EXECUTABLES[("drive_control", "im_identification")],
                                   config={"dt": dt, "machine": machine, "settings": json.dumps(settings)})
    return Scenario(name="im_identification",
                    title=f"IM self-commissioning (seed 001 Fig. 9-8): DC, single-phase locked-rotor and "
                          f"no-load tests, {n_per_period} samples/period, {repeats} periods averaged",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"im_identification": {}})


@scenario
def im_speed_step(speed: float = 1000 * RPM, t_step: float = 0.2, load: float = 0.0,
                  duration: float = 1.5, dt: float = 2e-4, seed: int = 0,
                  machine: str = "aeg_eam90sy4") -> Scenario:
    """Induction motor: sensorless IRFOC speed step from standstill (seed 000's rig)."""
    return _im_rig("im_speed_step", f"IM sensorless speed step 0 -> {speed / RPM:g} r/min",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   speed_profile={"kind": "ramp", "t0": t_step, "t1": t_step + 0.3, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": load},
                   parameters=_args(), analysis={"step": {"signal": "speed", "t0": t_step, "initial": 0.0,
                                                          "final": speed}})


@scenario
def im_protection(speed: float = 1000 * RPM, load: float = 12.0, t_load: float = 0.1,
                  energy_meter: bool = True, duration: float = 2.5, dt: float = 2e-4, seed: int = 0,
                  machine: str = "aeg_eam90sy4") -> Scenario:
    """Induction motor overload above rated torque (seed 000 section VI.A, Fig. 9): energy meter vs plain limiter.

    The load is the seed's dynamo on a resistor bank, switched in at ``t_load`` (before the
    speed ramp 0.2 -> 0.5 s to ``speed``): a torque proportional to speed, ``load`` N m at
    the target. With the plain limiter (``energy_meter`` false) the current limit stays at
    the rated amplitude and the drive settles where that torque balances the load, below
    the target; with the energy meter the transient current lets it reach the target, then
    the meter trips, the current is limited to rated and the speed falls back.
    """
    return _im_rig("im_protection", f"IM overload {load:g} N m at {speed / RPM:g} r/min "
                   f"({'energy meter' if energy_meter else 'plain limiter'})",
                   duration=duration, dt=dt, seed=seed, machine=machine, energy_meter=energy_meter,
                   speed_profile={"kind": "ramp", "t0": 0.2, "t1": 0.5, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": 0.0},
                   load_speed_gain={"kind": "step", "t0": t_load, "before": 0.0, "after": load / speed},
                   parameters=_args(), analysis={"im_protection": {"t_load": t_load, "speed": speed}})


@scenario
def im_load_step(speed: float = 1000 * RPM, load: float = 6.7, t_on: float = 1.0, t_rise: float = 2.0,
                 t_off: float = 5.0, adaptation: str = "lead", duration: float = 6.0, dt: float = 2e-4,
                 seed: int = 0, machine: str = "aeg_eam90sy4") -> Scenario:
    """Induction motor load test (seed 000 section VI.D, Figs. 12-13): rated load on the resistor bank, then released.

    At 1000 r/min (reference ramp 0.2 -> 0.5 s) the bank is turned up by hand from ``t_on``
    over ``t_rise`` seconds to ``load`` N m at the target speed (the dynamo's torque is
    proportional to speed), held, and switched off at ``t_off`` (within one period): the
    seed's "until the 28th second the torque is gradually being increased ... the load torque
    was released and so the motor is instantaneously accelerated". ``t_rise`` = ``dt`` makes
    the application a step too. Findings: the maximum speed error (seed: 16 r/min) and the
    measured vs simulated ``i_q`` (Fig. 13, ``rfoc_currents``). ``adaptation``: ``lead`` (the
    rig's design: lead + PI on the ``i_q`` mismatch crossing at 250 rad/s, load feed-forward
    to ``i_q*``) or ``pi`` (the slow PI without feed-forward; ``IRFOCConfig.for_machine``).
    """
    if adaptation not in ("lead", "pi"):
        raise ParameterError(f"scenario im_load_step: adaptation must be 'lead' or 'pi', got {adaptation!r}")
    k = load / speed
    gain = {"kind": "pwl", "points": [[t_on, 0.0], [t_on + max(t_rise, dt), k], [t_off, k],
                                      [t_off + dt, 0.0]]}
    return _im_rig("im_load_step", f"IM load test: {load:g} N m at {speed / RPM:g} r/min, "
                   f"applied over {t_rise:g} s, released at {t_off:g} s ({adaptation} adaptation)",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   gains=None if adaptation == "lead" else {"load_design": "pi", "load_feedforward": False},
                   speed_profile={"kind": "ramp", "t0": 0.2, "t1": 0.5, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": 0.0}, load_speed_gain=gain,
                   parameters=_args(),
                   analysis={"im_load_step": {"t_on": t_on, "t_off": t_off, "speed": speed,
                                              "t_rise": t_rise, "load": load}})


IM_ACCELERATION_VARIANTS = {
    # variant: (controller's estimator mode, simulated motor with static friction)
    "full": ("global", True),
    "no_deep_bar": ("thermal", True),          # without the skin-effect estimation
    "no_static_friction": ("global", False),   # no static friction in the simulated motor (1e)
}


@scenario
def im_acceleration(variant: str = "full", adaptation: str = "lead", speed: float = 1000 * RPM,
                    t0: float = 0.3, t_ramp: float = 1.3, load: float = 0.0, breakaway: float = 0.0,
                    duration: float = 2.6, dt: float = 2e-4, seed: int = 0,
                    machine: str = "aeg_eam90sy4") -> Scenario:
    """Induction motor acceleration test (seed 000 section VI.C, Fig. 11): reference ramped 0 -> 1000 r/min in 1.3 s, then held.

    ``variant``: ``full`` (the proposed scheme), ``no_deep_bar`` (without the skin-effect
    estimation: the estimator's thermal model only, the rotor's DC resistance and nominal
    leakage), ``no_static_friction`` (the simulated motor's mechanical equation without the
    static and Coulomb friction of Fig. 1). ``load``: the resistor bank's torque at the target
    speed [N m] (proportional to speed; 0: the dynamo's own friction only). ``adaptation``:
    the load-torque adaptation, ``lead`` (the rig's) or ``pi`` (slow, no feed-forward), as in
    ``im_load_step``; ``pi`` is the seed's plain PI on ``i_q(measured) - i_q(simulated)``.
    ``breakaway`` > 0: the motor set's static (breakaway) friction torque [N m], ``T_static``
    of (1e) and Fig. 1, in the simulated plant *and* in the controller's model (commissioned:
    the ``full`` variant knows it); 0 keeps the machine file's (0.15 N m). Findings: the
    tracking error during and after the ramp, its peak at the breakaway, the oscillation at
    the start and at the end of the ramp, and the simulated motor's speed error.
    """
    if adaptation not in ("lead", "pi"):
        raise ParameterError(f"scenario im_acceleration: adaptation must be 'lead' or 'pi', got {adaptation!r}")
    if not (math.isfinite(breakaway) and breakaway >= 0.0):
        raise ParameterError(f"scenario im_acceleration: breakaway must be >= 0 N m, got {breakaway!r}")
    if variant not in IM_ACCELERATION_VARIANTS:
        raise ParameterError(f"scenario im_acceleration: variant must be one of "
                             f"{', '.join(IM_ACCELERATION_VARIANTS)}, got {variant!r}")
    estimator, static = IM_ACCELERATION_VARIANTS[variant]
    gains = {} if static else {"static_friction": False}
    if adaptation == "pi":
        gains.update(load_design="pi", load_feedforward=False)
    # (1e) takes max(T_static, T_coulomb): a breakaway below the Coulomb torque means Coulomb
    friction = {"machine_overrides": json.dumps({"parameters": {"T_static": breakaway}})} if breakaway else {}
    return _im_rig("im_acceleration", f"IM acceleration 0 -> {speed / RPM:g} r/min in {t_ramp:g} s "
                   f"({variant}, {adaptation} adaptation"
                   + (f", breakaway {breakaway:g} N m)" if breakaway else ")"),
                   duration=duration, dt=dt, seed=seed, machine=machine, estimator=estimator,
                   gains=gains or None, plant_extra=friction, controller_extra=friction,
                   speed_profile={"kind": "ramp", "t0": t0, "t1": t0 + t_ramp, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": 0.0},
                   load_speed_gain={"kind": "constant", "value": load / speed},
                   parameters=_args(),
                   analysis={"im_acceleration": {"t0": t0, "t1": t0 + t_ramp, "speed": speed}})


@scenario
def im_steady_state(thermal_model: bool = True, thermal_time_scale: float = 1.0, speed: float = 1000 * RPM,
                    load: float = 3.35, duration: float = 4000.0, dt: float = 2e-4, seed: int = 0,
                    machine: str = "aeg_eam90sy4", record_every: int = 0) -> Scenario:
    """Induction motor steady state (seed 000 section VI.B, Fig. 10): 1000 r/min at half rated load while the motor heats, with and without the thermal model.

    The bank gives ``load`` N m at the target (proportional to speed) from the start; the
    reference ramps to ``speed`` over 0.2-0.5 s. ``thermal_model`` false runs the estimator
    without its thermal model (``estimator=deep_bar``: constant Rs, rotor at the initial
    temperature): the speed drifts as the plant heats. ``thermal_time_scale`` k > 1 divides
    both thermal capacitances, in the plant *and* in the estimator's model, by k: the
    temperatures then follow theta(t) = theta_1(k t) of the unscaled machine, with the same
    steady state, as long as the electrical and speed dynamics (< 0.3 s) stay fast against
    the scaled time constants (265 s / k, 1543 s / k); the thermal steps (plant 0.1 s,
    estimator 1 s) scale with 1/k too. ``-p thermal_time_scale=100 -p duration=40`` is the
    4000 s experiment in 40 s of simulated time; the default is the unscaled 4000 s run
    (thermal capacitances of the machine file), meant for ``rig run --composed``.
    ``record_every`` N: a composed run records the periodic topics at every N-th period only
    (the bag's description and ``rig.recording`` say so); 0 (default): every period for runs
    up to 60 s, every 100 ms (``round(0.1 / dt)`` periods) for longer ones: the findings
    (speed drift, temperatures) move with the thermal time constants (265 s, 1543 s), which
    40 000 samples per topic over 4000 s resolve, while the bag of every 10 ms (5.6 M
    messages at ~8 us each) would cost more wall time than the whole compiled loop; the
    supervisor's status events are always recorded. Findings: speed error and its drift,
    temperatures measured and estimated.
    """
    if not thermal_time_scale >= 1.0:
        raise ParameterError(f"scenario im_steady_state: thermal_time_scale must be >= 1, got {thermal_time_scale!r}")
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 0:
        raise ParameterError(f"scenario im_steady_state: record_every must be an integer >= 0, got {record_every!r}")
    if record_every == 0:
        record_every = 1 if duration <= 60.0 else max(1, round(0.1 / dt))
    from drive_core.im_params import ThermalParams

    base = ThermalParams()
    thermal = json.dumps({"C_s": base.C_s / thermal_time_scale, "C_r": base.C_r / thermal_time_scale})
    return _im_rig("im_steady_state", f"IM steady state {speed / RPM:g} r/min, {load:g} N m, "
                   f"{'with' if thermal_model else 'without'} thermal model"
                   f"{f' (thermal time / {thermal_time_scale:g})' if thermal_time_scale != 1 else ''}",
                   duration=duration, dt=dt, seed=seed, machine=machine,
                   estimator="global" if thermal_model else "deep_bar",
                   plant_extra={"thermal_params": thermal,
                                "thermal_period": max(dt, 0.1 / thermal_time_scale)},
                   controller_extra={"thermal_params": thermal,
                                     "estimator_period": max(dt, 1.0 / thermal_time_scale)},
                   speed_profile={"kind": "ramp", "t0": 0.2, "t1": 0.5, "v0": 0.0, "v1": speed},
                   load_profile={"kind": "constant", "value": 0.0},
                   load_speed_gain={"kind": "constant", "value": load / speed},
                   parameters=_args(),
                   analysis={"im_steady_state": {"speed": speed, "t_settled": 1.0,
                                                 "time_scale": thermal_time_scale}},
                   record_every=record_every)


# -- the PMSM rig of seed 003 (issue 4) -------------------------------------------------------

@scenario
def pmsm_speed_step(speed: float = 100.0, t_step: float = 0.02, load: float = 1.9,
                    harmonics: bool = True, cogging: bool = True, duration: float = 0.5,
                    dt: float = 1e-4, seed: int = 0, machine: str = "grcar_pmac",
                    load_ripple: float = 0.0, load_ripple_hz: float = 10.0) -> Scenario:
    """PMSM (seed 003): FOC with i_d = 0, speed step under 20 % load on the DC load machine; flux harmonics and cogging on.

    ``load_ripple`` [N m] makes the torque-controlled DC load machine emulate a periodic
    disturbance: ``load + load_ripple sin(2 pi load_ripple_hz t)`` from the speed step on.
    """
    common = {"dt": dt}
    load_profile = ({"kind": "constant", "value": load} if not load_ripple else
                    {"kind": "sine", "t0": t_step, "offset": load, "amplitude": load_ripple,
                     "frequency": load_ripple_hz, "phase": 0.0})
    cfg = {
        "plant": ("drive_plant", "pmsm_plant", {**common, "machine": machine, "seed": seed,
                                                "harmonics": harmonics, "cogging": cogging}),
        "controller": ("drive_control", "pmsm_foc_controller", {**common, "machine": machine}),
        "supervisor": ("drive_protection", "supervisor", {**common, "machine": machine}),
        "scenario": ("drive_rig", "scenario",
                     {**common, "speed_profile": json.dumps({"kind": "step", "t0": t_step, "before": 0.0,
                                                             "after": speed}),
                      "load_profile": json.dumps(load_profile),
                      "load_speed_gain": json.dumps({"kind": "constant", "value": 0.0})}),
    }
    nodes = {n: NodeSpec(pkg, exe, EXECUTABLES[(pkg, exe)], config=c) for n, (pkg, exe, c) in cfg.items()}
    return Scenario(name="pmsm_speed_step",
                    title=f"PMSM FOC speed step 0 -> {speed:g} rad/s, load {load:g} N m"
                          f"{'' if harmonics and cogging else ' (ideal machine)'}",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"step": {"signal": "speed", "t0": t_step, "initial": 0.0, "final": speed}})


@scenario
def pmsm_flux_estimation(speed: float = 50.0, load: float = 1.9, duration: float = 1.5,
                         psi0_init: float = 0.85, estimate_resistance: bool = False, tau: float = 0.1,
                         dt: float = 1e-4, seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """PMSM (seed 003 Fig. 3): Fourier-coefficient flux estimation in steady state at constant speed under 20 % load.

    The pmsm_speed_step node set with the plant started at ``speed`` (constant reference) and
    the ``pmsm_flux_estimator`` node added; the estimator starts from ``psi0_init`` times the
    nominal Psi_q0 and zero harmonics and must converge to the plant's Psi_q0, Psi_q6 =
    0.004 Vs and Psi_q12 = 0.002 Vs (GRCAR_PMAC_EXTRAS).
    """
    base = pmsm_speed_step(speed=speed, t_step=0.0, load=load, duration=duration, dt=dt, seed=seed,
                           machine=machine)
    nodes = dict(base.nodes)
    plant = nodes["plant"]
    nodes["plant"] = NodeSpec(plant.package, plant.executable, plant.stage,
                              config={**plant.config, "omega0": speed})
    sc = nodes["scenario"]
    nodes["scenario"] = NodeSpec(sc.package, sc.executable, sc.stage,
                                 config={**sc.config, "speed_profile": json.dumps({"kind": "constant",
                                                                                   "value": speed})})
    psi_pm = load_machine_with_overrides(machine, "").parameters.psi_pm
    nodes["pmsm_flux_estimator"] = NodeSpec(
        "drive_estimators", "pmsm_flux_estimator",
        EXECUTABLES[("drive_estimators", "pmsm_flux_estimator")],
        config={"dt": dt, "machine": machine, "design_speed": speed, "tau": tau,
                "p0": json.dumps([0.0, 0.0, psi0_init * psi_pm, 0.0, 0.0]),
                "estimate_resistance": estimate_resistance})
    return Scenario(name="pmsm_flux_estimation",
                    title=f"PMSM flux estimation (seed 003 Fig. 3) at {speed:g} rad/s, load {load:g} N m",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"pmsm_flux": {"window": 0.2}})


# -- seed 003's pulsating-torque reduction (issue 4, experiments 2-4) ----------------------

def _pmsm_compensation_rig(*, speed_profile: dict, load: float, torque_control: str,
                           cogging_compensation: bool, harmonics: bool, cogging: bool, omega0: float,
                           design_speed: float, tau: float, omega_w: float, encoder_cpr: int,
                           dt: float, seed: int, machine: str, estimator: bool = True) -> dict:
    """Nodes of the seed 003 Fig. 1 structure: plant (torque sensor on, high-resolution
    encoder), FOC with the classical or the feedback-linearising q axis (17)-(18) and the
    optional adaptive cogging compensation (20)-(23), the flux/torque estimator node (its
    coefficients reach the controller at lag 1; needed by the feedback-linearising law),
    supervisor, scenario."""
    if torque_control not in ("classical", "feedback_linearising"):
        raise ParameterError(f"torque_control: 'classical' or 'feedback_linearising', got {torque_control!r}")
    if torque_control == "feedback_linearising" and not estimator:
        raise ParameterError("the feedback-linearising torque controller needs the flux estimator node")
    common = {"dt": dt}
    sensors = json.dumps({"sensors": {"encoder_cpr": encoder_cpr}})
    cfg = {
        "plant": ("drive_plant", "pmsm_plant",
                  {**common, "machine": machine, "machine_overrides": sensors, "seed": seed,
                   "harmonics": harmonics, "cogging": cogging, "torque_sensor": True, "omega0": omega0}),
        "controller": ("drive_control", "pmsm_foc_controller",
                       {**common, "machine": machine, "torque_control": torque_control,
                        "cogging_compensation": cogging_compensation, "cogging_omega_w": omega_w}),
        "pmsm_flux_estimator": ("drive_estimators", "pmsm_flux_estimator",
                                # the high-resolution encoder needs no speed filter (a filter's lag
                                # would turn a real speed ripple into false EMF harmonics)
                                {**common, "machine": machine, "design_speed": design_speed, "tau": tau,
                                 "speed_filter": 0.0}),
        "supervisor": ("drive_protection", "supervisor", {**common, "machine": machine}),
        "scenario": ("drive_rig", "scenario",
                     {**common, "speed_profile": json.dumps(speed_profile),
                      "load_profile": json.dumps({"kind": "constant", "value": load}),
                      "load_speed_gain": json.dumps({"kind": "constant", "value": 0.0})}),
    }
    if not estimator:
        del cfg["pmsm_flux_estimator"]
    return {n: NodeSpec(pkg, exe, EXECUTABLES[(pkg, exe)], config=c) for n, (pkg, exe, c) in cfg.items()}


@scenario
def pmsm_ripple_compensation(speed: float = 5.0, t_step: float = 0.1, load: float = 1.9,
                             torque_control: str = "feedback_linearising", harmonics: bool = True,
                             cogging: bool = False, duration: float = 1.5, window: float = 0.5,
                             tau: float = 0.1, encoder_cpr: int = 1048576, dt: float = 1e-4,
                             seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """PMSM (seed 003 Fig. 4): speed step under 20 % load with the classical or the feedback-linearising torque controller (17)-(18); torque and speed ripple.

    Flux harmonics on (Psi_q6 = 4 mVs, Psi_q12 = 2 mVs), cogging off (experiment 3 has it),
    the flux estimator node converging from the nominal psi_pm during the run; ripple
    measured over the last ``window`` s (``-p torque_control=classical`` for the baseline).
    """
    nodes = _pmsm_compensation_rig(
        speed_profile={"kind": "step", "t0": t_step, "before": 0.0, "after": speed}, load=load,
        torque_control=torque_control, cogging_compensation=False, harmonics=harmonics, cogging=cogging,
        omega0=0.0, design_speed=speed, tau=tau, omega_w=20.0, encoder_cpr=encoder_cpr, dt=dt, seed=seed,
        machine=machine)
    return Scenario(name="pmsm_ripple_compensation",
                    title=f"PMSM ripple compensation (seed 003 Fig. 4): {torque_control} torque control, "
                          f"step to {speed:g} rad/s, load {load:g} N m",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"step": {"signal": "speed", "t0": t_step, "initial": 0.0, "final": speed},
                              "pmsm_ripple": {"t0": duration - window, "t1": duration}})


@scenario
def pmsm_cogging_compensation(speeds: list = None, plateau: float = 1.2, ramp: float = 0.3,
                              load: float = 1.9, compensation: bool = True, omega_w: float = 20.0,
                              harmonics: bool = False, encoder_cpr: int = 1048576, dt: float = 1e-4,
                              seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """PMSM (seed 003 Fig. 2): speed tracking through a staircase of speeds at 20 % load with or without the adaptive cogging compensation (20)-(23); speed oscillation at each speed.

    The reference ramps (``ramp`` s) to each of ``speeds`` [rad/s] (default 2, 4, 8, 16, 32)
    and holds it for ``plateau`` s; the oscillation is measured over the second half of each
    plateau. Cogging on, flux harmonics off (their 6th/12th orders coincide with the cogging
    orders 24/48 per revolution; experiment 2 treats them), classical torque controller.
    """
    speeds = [2.0, 4.0, 8.0, 16.0, 32.0] if speeds is None else [float(v) for v in speeds]
    if not speeds or any(not (math.isfinite(v) and v > 0) for v in speeds):
        raise ParameterError(f"scenario pmsm_cogging_compensation: speeds must be > 0 rad/s, got {speeds!r}")
    points, t, prev, windows = [[0.0, 0.0]], 0.2, 0.0, []
    for v in speeds:
        points += [[t, prev], [t + ramp, v]]
        windows.append([t + ramp + 0.5 * plateau, t + ramp + plateau, v])
        t, prev = t + ramp + plateau, v
    nodes = _pmsm_compensation_rig(
        speed_profile={"kind": "pwl", "points": points}, load=load, torque_control="classical",
        cogging_compensation=compensation, harmonics=harmonics, cogging=True, omega0=0.0,
        design_speed=max(speeds[0], 1.0), tau=0.1, omega_w=omega_w, encoder_cpr=encoder_cpr, dt=dt,
        seed=seed, machine=machine, estimator=False)
    return Scenario(name="pmsm_cogging_compensation",
                    title=f"PMSM cogging compensation (seed 003 Fig. 2): "
                          f"{'with' if compensation else 'without'} adaptive compensation, "
                          f"speeds {', '.join(f'{v:g}' for v in speeds)} rad/s, load {load:g} N m",
                    duration=t, nodes=nodes, parameters={**_args(), "speeds": speeds},
                    analysis={"pmsm_cogging": {"windows": windows}})


@scenario
def pmsm_spectra(speed: float = 5.0, load: float = 1.9, compensation: bool = True, harmonics: bool = True,
                 cogging: bool = False, duration: float = 2.5, window: float = 1.6, tau: float = 0.1,
                 encoder_cpr: int = 1048576, dt: float = 1e-4, seed: int = 0,
                 machine: str = "grcar_pmac") -> Scenario:
    """PMSM (seed 003 Fig. 5): discrete spectra of the estimated torque and the speed in steady state, with or without compensation.

    Plant started at ``speed`` (constant reference, 20 % load); with ``compensation`` the
    feedback-linearising torque controller (17)-(18) (and, with ``cogging`` on, the adaptive
    cogging compensation), without it the classical FOC. Spectra over the last ``window`` s.
    """
    nodes = _pmsm_compensation_rig(
        speed_profile={"kind": "constant", "value": speed}, load=load,
        torque_control="feedback_linearising" if compensation else "classical",
        cogging_compensation=compensation and cogging, harmonics=harmonics, cogging=cogging,
        omega0=speed, design_speed=speed, tau=tau, omega_w=20.0, encoder_cpr=encoder_cpr, dt=dt, seed=seed,
        machine=machine)
    return Scenario(name="pmsm_spectra",
                    title=f"PMSM spectra (seed 003 Fig. 5) at {speed:g} rad/s, load {load:g} N m, "
                          f"{'with' if compensation else 'without'} compensation",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"pmsm_spectra": {"t0": duration - window, "t1": duration}})


@scenario
def pmsm_torque_constant_heating(identified: bool = True, torque: float = 8.0, speed: float = 60.0,
                                 duration: float = 8.0, thermal_speedup: float = 500.0,
                                 encoder_cpr: int = 1048576, dt: float = 1e-4, seed: int = 0,
                                 machine: str = "grcar_pmac") -> Scenario:
    """PMSM torque control under magnet heating (seed 001 Fig. 9-6): i_q* = t*/K_t with the nominal or the identified torque constant; torque error over a heating run.

    Torque control at ``torque`` N m (no speed loop) against the load machine emulating a
    dynamo on a resistor bank (``torque / speed`` N m s/rad: the shaft settles near ``speed``),
    heat capacities divided by ``thermal_speedup`` (the run stands for ``thermal_speedup x
    duration`` s of operation). With ``identified`` the controller uses K^_t = 3/2 p Psi^_q0 of
    the flux-estimator node (its resistance from the measured winding temperature); the rig's
    torque sensor measures the result.
    """
    if not (math.isfinite(speed) and speed > 0 and math.isfinite(torque) and torque > 0):
        raise ParameterError(f"scenario pmsm_torque_constant_heating: torque and speed must be > 0, "
                             f"got {torque!r}, {speed!r}")
    nodes = _pmsm_compensation_rig(
        speed_profile={"kind": "constant", "value": 0.0}, load=0.0, torque_control="classical",
        # tau = 0.3 s for the estimator: the heating is slow
        cogging_compensation=False, harmonics=True, cogging=True, omega0=0.0, design_speed=speed, tau=0.3,
        omega_w=20.0, encoder_cpr=encoder_cpr, dt=dt, seed=seed, machine=machine)
    plant, ctrl, est, sc = (nodes[k] for k in ("plant", "controller", "pmsm_flux_estimator", "scenario"))
    nodes["plant"] = NodeSpec(plant.package, plant.executable, plant.stage,
                              config={**plant.config, "thermal_speedup": thermal_speedup})
    nodes["controller"] = NodeSpec(ctrl.package, ctrl.executable, ctrl.stage, config={
        **ctrl.config, "torque_profile": json.dumps({"kind": "constant", "value": torque}),
        "torque_constant": "identified" if identified else "nominal"})
    nodes["pmsm_flux_estimator"] = NodeSpec(est.package, est.executable, est.stage,
                                            config={**est.config, "resistance_from_temperature": True})
    nodes["scenario"] = NodeSpec(sc.package, sc.executable, sc.stage, config={
        **sc.config, "load_speed_gain": json.dumps({"kind": "constant", "value": torque / speed})})
    return Scenario(name="pmsm_torque_constant_heating",
                    title=f"PMSM torque control {torque:g} N m under magnet heating (seed 001 Fig. 9-6), "
                          f"{'identified' if identified else 'nominal'} K_t, {duration * thermal_speedup / 60:g} "
                          f"min of heating",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"pmsm_kt_heating": {"torque": torque, "thermal_speedup": thermal_speedup,
                                                  "window": 0.2, "t_start": 0.1}})


# -- seed 001 §9.2.1 / §9.3.1 on the PMSM rig (issue 4, experiment 5; sensorless estimators) --

def _pmsm_with_estimator(base: Scenario, node: str, config: dict, *, omega0: float,
                         speed_profile: dict, encoder_cpr: int, dead_time: float = 0.0) -> dict:
    """The nodes of ``base`` (a pmsm_speed_step) with the plant started at ``omega0``, the
    given speed profile, the plant's encoder at ``encoder_cpr`` counts/rev, its inverter's
    ``dead_time`` [s], and ``node`` added."""
    nodes = dict(base.nodes)
    plant, sc = nodes["plant"], nodes["scenario"]
    ovr = {"sensors": {"encoder_cpr": encoder_cpr}}
    if dead_time:
        ovr["converter"] = {"dead_time": dead_time}
    import yaml     # the overrides are read as YAML, which takes JSON's 1e-06 for a string

    nodes["plant"] = NodeSpec(plant.package, plant.executable, plant.stage, config={
        **plant.config, "omega0": omega0,
        "machine_overrides": yaml.safe_dump(ovr, default_flow_style=True).strip()})
    nodes["scenario"] = NodeSpec(sc.package, sc.executable, sc.stage,
                                 config={**sc.config, "speed_profile": json.dumps(speed_profile)})
    nodes[node] = NodeSpec("drive_estimators", node, EXECUTABLES[("drive_estimators", node)], config=config)
    return nodes


@scenario
def pmsm_identification(speed: float = 100.0, load: float = 7.46, duration: float = 1.0,
                        L0_factor: float = 1.3, Ke0_factor: float = 0.8, mras_tau: float = 0.05,
                        str_memory: float = 0.1, design_speed: float = 100.0, design_current: float = 8.0,
                        harmonics: bool = True, cogging: bool = True, encoder_cpr: int = 1048576,
                        dead_time: float = 0.0, voltage: str = "applied", window: float = 0.2,
                        dt: float = 1e-4, seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """PMSM identification of L and K_e (seed 001 Figs. 9-2..9-5): the STR (9.4) and MRAS (9.5)-(9.9) identifiers at one speed and load.

    The pmsm_speed_step FOC (i_d = 0, encoder) with the plant started at ``speed`` [rad/s]
    (constant reference) against ``load`` N m of the DC load machine (default 7.46 N m:
    i_q = 13 A, the seed's heavy load; 1.49 N m gives its 2.6 A), the ``brushless_identifier``
    node starting both identifiers at ``L0_factor`` x Lq and ``Ke0_factor`` x psi_pm.
    Estimates averaged over the last ``window`` s against the plant's L and its K_e = psi_pm at
    the recorded magnet temperature. ``dead_time`` [s] puts the inverter's dead time on (the
    plant's applied voltage then differs from the command); ``voltage`` = ``commanded``
    makes the identifiers use the controller's voltage command, as a drive without voltage
    sensors does, instead of the applied voltage. The grid of experiment 5 is
    ``python -m drive_rig.brushless_analysis grid``.
    """
    base = pmsm_speed_step(speed=speed, t_step=0.0, load=load, harmonics=harmonics, cogging=cogging,
                           duration=duration, dt=dt, seed=seed, machine=machine)
    nodes = _pmsm_with_estimator(
        base, "brushless_identifier",
        {"dt": dt, "machine": machine, "L0_factor": L0_factor, "Ke0_factor": Ke0_factor,
         "mras_tau": mras_tau, "str_memory": str_memory, "design_speed": design_speed,
         "design_current": design_current, "voltage": voltage},
        omega0=speed, speed_profile={"kind": "constant", "value": speed}, encoder_cpr=encoder_cpr,
        dead_time=dead_time)
    return Scenario(name="pmsm_identification",
                    title=f"PMSM identification of L and K_e (seed 001 Figs. 9-2..9-5) at {speed:g} rad/s, "
                          f"load {load:g} N m, {voltage} voltage"
                          f"{f', dead time {dead_time * 1e6:g} us' if dead_time else ''}",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"pmsm_identification": {"window": window}})


@scenario
def pmsm_sensorless_estimation(speed: float = 100.0, t_ramp: float = 0.4, load: float = 1.9,
                               theta0: float = -1.5, L_factor: float = 1.0,
                               R_factor: float = 1.0, Ke_factor: float = 1.0, cm_gains: str = "",
                               duration: float = 0.8,
                               harmonics: bool = True, cogging: bool = True, encoder_cpr: int = 1048576,
                               dt: float = 1e-4, seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """PMSM sensorless angle estimation (seed 001 §9.3.1, Figs. 9-12/9-13): voltage-model (9.16)-(9.18) and current-model (9.19)-(9.23) estimators open loop beside the encoder.

    The pmsm_speed_step FOC on the encoder, the reference ramped 0 -> ``speed`` over
    [0.05, 0.05 + ``t_ramp``] s under ``load`` N m, and the ``brushless_sensorless`` node, which
    uses no shaft sensor, started at the electrical angle ``theta0`` [rad] while the rotor
    stands at 0 (the plant starts at the encoder's zero: the angle is unknown to the
    estimators). The recording compares both estimates with the encoder
    (angle error against speed, start-up, steady state). ``L_factor``, ``R_factor``,
    ``Ke_factor`` detune the estimators' models; ``cm_gains`` (JSON ``K_theta``, ``K_omega``,
    ``K_omega_i``) replaces the current model's type-2 design (the node's ``cm_gains``).
    """
    base = pmsm_speed_step(speed=speed, t_step=0.0, load=load, harmonics=harmonics, cogging=cogging,
                           duration=duration, dt=dt, seed=seed, machine=machine)
    nodes = _pmsm_with_estimator(
        base, "brushless_sensorless",
        {"dt": dt, "machine": machine, "theta0": theta0, "L_factor": L_factor, "R_factor": R_factor,
         "Ke_factor": Ke_factor, "cm_gains": cm_gains},
        omega0=0.0, speed_profile={"kind": "ramp", "t0": 0.05, "t1": 0.05 + t_ramp, "v0": 0.0, "v1": speed},
        encoder_cpr=encoder_cpr)
    return Scenario(name="pmsm_sensorless_estimation",
                    title=f"PMSM sensorless angle estimation (seed 001 §9.3.1): ramp to {speed:g} rad/s, "
                          f"load {load:g} N m, estimators open loop",
                    duration=duration, nodes=nodes, parameters=_args(),
                    analysis={"pmsm_sensorless": {"t_ramp_end": 0.05 + t_ramp}})


@scenario
def pmsm_sensorless_speed_step(speed: float = 100.0, t_ramp: float = 0.3, speed_step: float = 250.0,
                               t_step: float = 0.6, load: float = 1.9, t_load: float = 0.25,
                               estimator: str = "current_model", L_factor: float = 1.0, R_factor: float = 1.0,
                               Ke_factor: float = 1.0, cm_gains: str = "",
                               theta0: float = 0.0, duration: float = 0.9, harmonics: bool = True,
                               cogging: bool = True, encoder_cpr: int = 1048576, dt: float = 1e-4,
                               seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """PMSM sensorless speed control (seed 001 §9.3.1): the FOC's loop closed on the voltage- or current-model estimate, speed ramp then step.

    The pmsm_sensorless_estimation node set with the controller's ``angle_source`` =
    ``estimator`` (``current_model`` or ``voltage_model``): angle and speed from the
    ``brushless_sensorless`` node's estimate at lag 1, the encoder for verification only.
    Reference ramped 0 -> ``speed`` over [0.05, 0.05 + ``t_ramp``] s, then stepped to
    ``speed_step`` at ``t_step``; the DC load machine's ``load`` N m is stepped on at
    ``t_load``, once the EMF is large enough to be seen (at standstill both estimators are
    blind: a load applied from rest drives the rotor backwards against the assumed direction
    and the estimate never locks). The estimators start at ``theta0`` [rad] (the controller's
    angle at k = 0) with the rotor at rest at 0. The default step 100 -> 250 rad/s holds the
    speed loop at the FOC's current limit (2 x rated) for about 9 ms. ``L_factor``,
    ``R_factor``, ``Ke_factor`` and ``cm_gains`` as pmsm_sensorless_estimation (robustness to
    the model's parameters with the loop closed; the current model's tuning).
    """
    args = _args()
    base = pmsm_sensorless_estimation(speed=speed, t_ramp=t_ramp, load=load, theta0=theta0,
                                      L_factor=L_factor, R_factor=R_factor, Ke_factor=Ke_factor,
                                      cm_gains=cm_gains, duration=duration,
                                      harmonics=harmonics, cogging=cogging, encoder_cpr=encoder_cpr, dt=dt,
                                      seed=seed, machine=machine)
    nodes = dict(base.nodes)
    ctl, sc = nodes["controller"], nodes["scenario"]
    nodes["controller"] = NodeSpec(ctl.package, ctl.executable, ctl.stage,
                                   config={**ctl.config, "angle_source": estimator, "estimate_theta0": theta0})
    prof = {"kind": "pwl", "points": [[0.05, 0.0], [0.05 + t_ramp, speed], [t_step, speed],
                                      [t_step + 1e-9, speed_step]]}
    nodes["scenario"] = NodeSpec(sc.package, sc.executable, sc.stage,
                                 config={**sc.config, "speed_profile": json.dumps(prof),
                                         "load_profile": json.dumps({"kind": "step", "t0": t_load,
                                                                     "before": 0.0, "after": load})})
    return Scenario(name="pmsm_sensorless_speed_step",
                    title=f"PMSM sensorless speed control on the {estimator.replace('_', ' ')} (seed 001 §9.3.1): "
                          f"ramp to {speed:g} rad/s, step to {speed_step:g} rad/s, load {load:g} N m",
                    duration=duration, nodes=nodes, parameters=args,
                    analysis={"pmsm_sensorless": {"t_ramp_end": 0.05 + t_ramp, "t_step": t_step,
                                                  "t_load": t_load, "estimators": [f"sensorless_{estimator}"]}})


# -- the concealed-effect benchmark's experiment (issue 5; drive_diagnosis.bench) ---------------

#: the rig (its speed-step scenario: machine file and control period dt) of each machine kind
DIAGNOSIS_RIGS = {"dc": "speed_step", "pmsm": "pmsm_speed_step", "induction": "im_speed_step"}
#: the length [s] of the excitation's speed and load pattern (repeated up to the duration)
DIAGNOSIS_PERIOD = 2.0
#: the IM excitation's rotor magnetising-current reference [A] (rated 2.2 A): at reduced flux
#: the same torque takes a larger i_q and a slip frequency ``i_q / (tau_r i_mr)`` where the
#: deep-bar Rr shows (95th percentile 19-23 Hz: Rr +3-5 %; at rated flux and slip <= 0.23 %)
DIAGNOSIS_IM_IMR = 0.6
#: per kind, the pattern's speed corners [t s, omega_m rad/s] (linear between) and load
#: steps [t s, T_L N m]: reversals and load steps of both signs (the IM's at the current
#: limit, to 3 N m = 45 % of rated, at reduced flux)
_DIAGNOSIS_PATTERNS = {
    "dc": ([[0, 0], [0.05, 150], [0.3, 150], [0.45, -100], [0.7, -100], [0.8, 40], [1.0, 250],
            [1.2, 250], [1.35, -200], [1.6, -200], [1.7, 0], [1.8, 80], [2.0, 80]],
           [[0, 0], [0.2, 0.6], [0.55, -0.4], [0.9, 0.9], [1.3, 0.2], [1.65, -0.7], [1.85, 0.3]]),
    "induction": ([[0, 0], [0.05, 60], [0.3, 60], [0.45, -40], [0.7, -40], [0.8, 20], [1.0, 80],
                   [1.2, 80], [1.35, -70], [1.6, -70], [1.7, 0], [1.8, 30], [2.0, 30]],
                  [[0, 0], [0.2, 2.0], [0.55, -1.5], [0.9, 3.0], [1.3, 1.0], [1.65, -2.5], [1.85, 1.0]]),
    "pmsm": ([[0, 0], [0.05, 30], [0.3, 30], [0.45, -20], [0.7, -20], [0.8, 10], [1.0, 40],
              [1.2, 40], [1.35, -35], [1.6, -35], [1.7, 0], [1.8, 15], [2.0, 15]],
             [[0, 0], [0.2, 2.5], [0.55, -1.5], [0.9, 4.0], [1.3, 1.0], [1.65, -3.0], [1.85, 1.5]]),
}


def diagnosis_excitation_profiles(kind: str, duration: float = DIAGNOSIS_PERIOD) -> tuple[dict, dict]:
    """The diagnosis excitation's speed reference (``pwl``, rad/s) and load torque (``steps``,
    N m) profiles (drive_core.profiles JSON): the kind's :data:`DIAGNOSIS_PERIOD` pattern
    repeated up to ``duration`` [s], each repetition's first corner 1 ms after the last's end."""
    if kind not in _DIAGNOSIS_PATTERNS:
        raise ParameterError(f"scenario diagnosis_excitation: kind must be one of "
                             f"{', '.join(sorted(_DIAGNOSIS_PATTERNS))}, got {kind!r}")
    sp, ld = _DIAGNOSIS_PATTERNS[kind]
    reps = max(1, int(math.ceil(duration / DIAGNOSIS_PERIOD)))

    def repeat(points):
        return [[p[0] + r * DIAGNOSIS_PERIOD + (1e-3 if r and p[0] == 0 else 0.0), p[1]]
                for r in range(reps) for p in points]
    return {"kind": "pwl", "points": repeat(sp)}, {"kind": "steps", "points": repeat(ld)}


@scenario
def diagnosis_excitation(kind: str = "dc", duration: float = DIAGNOSIS_PERIOD, seed: int = 0,
                         machine_overrides: str = "") -> Scenario:
    """Diagnosis excitation (issue 5): speed reversals and load steps under closed-loop speed control on the DC, PMSM or IM rig, every node on the nominal model (the recordings of the concealed-effect benchmark, `rig diagnose-bench`).

    ``kind`` (``dc`` | ``pmsm`` | ``induction``) picks the rig of :data:`DIAGNOSIS_RIGS`
    (its machine file and control period): the DC servo's cascaded PI, the PMSM's FOC with
    i_d = 0 (flux harmonics and cogging off: the nominal model is the ideal machine), the
    IM's IRFOC at the reduced flux :data:`DIAGNOSIS_IM_IMR` with constant parameters (the
    plant's thermal and deep-bar models off, the controller's estimator none: a plain T
    circuit). Speed and load follow :func:`diagnosis_excitation_profiles` over ``duration``
    [s]; ``seed`` seeds the plant's sensor noise. ``machine_overrides`` (JSON/YAML text of
    machine-file sections, as ``drive_core.machines.load_machine_with_overrides``) is the
    nominal model's deviation from the machine file, given to every node that loads the
    machine (the plant included: the benchmark swaps in its truth plant, the recording's
    description keeps this nominal one).
    """
    args = _args()
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ParameterError(f"scenario diagnosis_excitation: duration must be a finite time > 0 s, "
                             f"got {duration!r}")
    sp, ld = diagnosis_excitation_profiles(kind, duration)
    rig = parameters(DIAGNOSIS_RIGS[kind])
    machine, dt = rig["machine"], rig["dt"]
    try:
        load_machine_with_overrides(machine, machine_overrides)
    except ParameterError as exc:
        raise ParameterError(f"scenario diagnosis_excitation: machine_overrides on {machine}: {exc}") from None
    title = f"Diagnosis excitation ({kind}): speed reversals and load steps over {duration:g} s"
    analysis = {"tracking": {"t0": 0.0, "t1": duration}}
    if kind == "dc":
        sc = _dc_rig("diagnosis_excitation", title, duration=duration, dt=dt, seed=seed, machine=machine,
                     speed_profile=sp, load_profile=ld, parameters=args, analysis=analysis)
    elif kind == "induction":
        sc = _im_rig("diagnosis_excitation", title, duration=duration, dt=dt, seed=seed, machine=machine,
                     speed_profile=sp, load_profile=ld, estimator="none", thermal=False, deep_bar=False,
                     controller_extra={"imr_rated": DIAGNOSIS_IM_IMR}, parameters=args, analysis=analysis)
    else:
        base = pmsm_speed_step(harmonics=False, cogging=False, duration=duration, dt=dt, seed=seed,
                               machine=machine)
        s = base.nodes["scenario"]
        nodes = dict(base.nodes, scenario=NodeSpec(s.package, s.executable, s.stage, config={
            **s.config, "speed_profile": json.dumps(sp), "load_profile": json.dumps(ld)}))
        sc = Scenario(name="diagnosis_excitation", title=title, duration=duration, nodes=nodes,
                      parameters=args, analysis=analysis)
    # the nominal model in every node that loads the machine
    nodes = {n: NodeSpec(ns.package, ns.executable, ns.stage, config=(
        {**ns.config, "machine_overrides": machine_overrides} if "machine" in ns.config else ns.config))
        for n, ns in sc.nodes.items()}
    return Scenario(name=sc.name, title=sc.title, duration=sc.duration, nodes=nodes,
                    parameters=args, analysis=sc.analysis, record_every=sc.record_every)


# seed 001 §9.4 motion control on the PMSM and the IRFOC's speed accuracy (Fig. 9-16) (issue 6)
# register their scenarios here, in the one registry
from . import motion_scenarios, speed_accuracy  # noqa: E402,F401
