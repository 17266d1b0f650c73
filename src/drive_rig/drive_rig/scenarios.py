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
            deep_bar: bool = True, parameters: dict | None = None,
            analysis: dict | None = None) -> Scenario:
    """Assemble the IM rig: plant (IM + inverter + dynamo), sensorless IRFOC, supervisor, scenario."""
    common = {"dt": dt}
    cfg = {
        "plant": ("drive_plant", "im_plant",
                  {**common, "machine": machine, "seed": seed, "thermal": thermal, "deep_bar": deep_bar}),
        "controller": ("drive_control", "irfoc_controller",
                       {**common, "machine": machine, "estimator": estimator}),
        "supervisor": ("drive_protection", "supervisor",
                       {**common, "machine": machine, "energy_meter": energy_meter}),
        "scenario": ("drive_rig", "scenario",
                     {**common, "speed_profile": json.dumps(speed_profile),
                      "load_profile": json.dumps(load_profile),
                      "load_speed_gain": json.dumps(load_speed_gain or {"kind": "constant", "value": 0.0})}),
    }
    nodes = {n: NodeSpec(pkg, exe, EXECUTABLES[(pkg, exe)], config=c) for n, (pkg, exe, c) in cfg.items()}
    return Scenario(name=name, title=title, duration=duration, nodes=nodes,
                    parameters=parameters or {}, analysis=analysis or {})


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


# -- the PMSM rig of seed 003 (issue 4) -------------------------------------------------------

@scenario
def pmsm_speed_step(speed: float = 100.0, t_step: float = 0.02, load: float = 1.9,
                    harmonics: bool = True, cogging: bool = True, duration: float = 0.5,
                    dt: float = 1e-4, seed: int = 0, machine: str = "grcar_pmac") -> Scenario:
    """PMSM (seed 003): FOC with i_d = 0, speed step under 20 % load on the DC load machine; flux harmonics and cogging on."""
    common = {"dt": dt}
    cfg = {
        "plant": ("drive_plant", "pmsm_plant", {**common, "machine": machine, "seed": seed,
                                                "harmonics": harmonics, "cogging": cogging}),
        "controller": ("drive_control", "pmsm_foc_controller", {**common, "machine": machine}),
        "supervisor": ("drive_protection", "supervisor", {**common, "machine": machine}),
        "scenario": ("drive_rig", "scenario",
                     {**common, "speed_profile": json.dumps({"kind": "step", "t0": t_step, "before": 0.0,
                                                             "after": speed}),
                      "load_profile": json.dumps({"kind": "constant", "value": load}),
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
