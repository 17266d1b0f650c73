"""The stage protocol: one period of one node's work, free of transport.

A *stage* wraps a pure core (plant, controller, estimator, supervisor, scenario) with the
rig's lockstep conventions (docs/architecture.md, "Time and the lockstep protocol"):

- it declares its parameters (:class:`ParamSpec`: name, default, type, description),
  which a ROS node declares as ROS parameters and the composed runner passes as a dict;
- it declares its inputs (:class:`InputSpec`: topic key and *lag*: the input consumed
  at step ``k`` is the one stamped ``t_{k - lag}``) and its outputs (topic keys);
- ``step(k, t_ns, inputs)`` turns the flat input values of period ``k`` (``None`` for an
  input that is absent: not yet available at ``k = 0`` for a lagged input, or declared
  lost by the node's timeout) into flat output values, stamped ``t_ns`` for reactive
  stages and ``t_ns + dt_ns`` for *leading* stages (the plant and the scenario, whose
  outputs describe the next period).

Because both the ROS node and the composed runner call exactly these methods in the
same order, the graph run and the composed run produce the same samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from .errors import ParameterError


@dataclass(frozen=True)
class ParamSpec:
    """A node parameter: ``name``, ``default`` (its type is the parameter's type), doc."""

    name: str
    default: Any
    description: str

    def coerce(self, value: Any, where: str) -> Any:
        kind = type(self.default)
        if kind is bool:
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ("true", "false"):
                return value.lower() == "true"
        elif kind is int:
            if isinstance(value, int) and not isinstance(value, bool):
                return value
        elif kind is float:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                return float(value)
        elif kind is str:
            if isinstance(value, str):
                return value
        raise ParameterError(f"{where}.{self.name}: expected {kind.__name__}, got {value!r}")


@dataclass(frozen=True)
class InputSpec:
    """An input topic; ``lag`` periods of delay; ``optional`` inputs are never waited for."""

    key: str
    lag: int = 0
    optional: bool = False


class Stage:
    """Base class; subclasses set the class attributes and implement :meth:`step`."""

    name = "stage"            # default node name
    PARAMS: tuple = ()
    INPUTS: tuple = ()
    OUTPUTS: tuple = ()
    leading = False           # outputs are stamped t_k + dt (plant, scenario)
    master = False            # owns time: steps t_k -> t_k+1 (the plant)
    # the ROS node shell ("module:Class") that hosts this stage; None: drive_ros.node.StageNode
    # (a string, so the pure core never imports rclpy)
    NODE_SHELL: str | None = None

    @classmethod
    def param_specs(cls) -> tuple:
        return COMMON_PARAMS + tuple(cls.PARAMS)

    @classmethod
    def resolve_config(cls, values: Mapping[str, Any] | None = None) -> dict:
        """Defaults overlaid with ``values``; unknown names and wrong types are errors."""
        values = dict(values or {})
        specs = {p.name: p for p in cls.param_specs()}
        unknown = sorted(set(values) - set(specs))
        if unknown:
            raise ParameterError(f"{cls.name}: unknown parameter(s) {', '.join(unknown)}; "
                                 f"known: {', '.join(specs)}")
        return {n: (p.coerce(values[n], cls.name) if n in values else p.default)
                for n, p in specs.items()}

    def __init__(self, config: Mapping[str, Any] | None = None):
        self.config = self.resolve_config(config)
        dt = self.config["dt"]
        if not dt > 0:
            raise ParameterError(f"{self.name}.dt: control period must be > 0 s, got {dt!r}")
        self.dt = dt
        self.dt_ns = int(round(dt * 1e9))
        if self.dt_ns <= 0:
            raise ParameterError(f"{self.name}.dt: {dt!r} s is below 1 ns")

    # -- protocol -------------------------------------------------------------------
    def active_inputs(self) -> tuple:
        """The inputs this configuration uses (subclasses drop disabled ones)."""
        return tuple(self.INPUTS)

    def inputs_used(self) -> tuple:
        """:meth:`active_inputs`, computed once (the configuration does not change)."""
        cached = self.__dict__.get("_inputs_used")
        if cached is None:
            cached = self.__dict__["_inputs_used"] = tuple(self.active_inputs())
        return cached

    def missing(self, k: int, available: Mapping[str, Any]) -> list[str]:
        """Inputs still to wait for at step ``k`` given those ``available``."""
        return [i.key for i in self.inputs_used()
                if not i.optional and k - i.lag >= 0 and i.key not in available]

    def initial_outputs(self) -> dict[str, dict]:
        """Outputs at ``t_0`` published before the first step (leading stages)."""
        return {}

    def step(self, k: int, t_ns: int, inputs: Mapping[str, Any]) -> dict[str, dict]:
        raise NotImplementedError

    def describe(self) -> dict:
        """What goes into the experiment description for this stage."""
        return {"stage": type(self).__name__, "parameters": dict(self.config)}


def json_mapping(text: str, where: str) -> dict:
    """A JSON-mapping string parameter (gains, overrides) as a dict; "" is {}."""
    import json

    try:
        value = json.loads(text) if text.strip() else {}
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{where}: not valid JSON ({exc.msg})") from None
    if not isinstance(value, dict):
        raise ParameterError(f"{where}: must be a JSON mapping, got {text!r}")
    return value


COMMON_PARAMS = (
    ParamSpec("dt", 1.0e-4, "control period [s]; every node of a run must use the same"),
    ParamSpec("rig_namespace", "/rig", "namespace of the rig's topics"),
)
