"""Machine descriptions: typed, validated parameter sets loaded from one YAML format.

The file format is the contract's CSV sidecar (``shared/design/rig-contract.md``,
"CSV recordings"): ``machine``, ``parameters``, and optional ``rated``, ``converter``,
``sensors`` and ``load`` sections, SI units throughout. The rig's own machine files
(``drive_core/machines/*.yaml``) use the same keys and may carry more. The same
:class:`MachineSpec` is given to the plant (the truth), the controller and the
estimators (their nominal model), so a detuned estimator is one changed field.

Every value is checked on load: an unknown key, a missing key, a non-numeric,
non-finite or non-physical value (negative resistance, zero inertia) raises
:class:`~drive_core.errors.ParameterError` naming the key and the rule.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from .yamlio import safe_load as _yaml_load
from .errors import ParameterError

MACHINE_DIR = Path(__file__).parent / "machines"


def _param(unit: str, rule: str, doc: str, default: Any = dataclasses.MISSING):
    """A dataclass field carrying its unit, validity rule (``>0``, ``>=0``, ``any``) and doc."""
    meta = {"unit": unit, "rule": rule, "doc": doc}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


class _Validated:
    """Mixin: construction from a mapping with checks that name the offending key."""

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, section: str,
                     may_be_unknown: tuple[str, ...] = ()):
        """Validate ``data``; a required key named in ``may_be_unknown`` that is absent is
        left ``None`` (not measured: e.g. the electrical parameters in the sidecar of a
        current-controlled drive), every other missing required key is an error."""
        data = dict(data or {})
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ParameterError(
                f"{section}: unknown parameter(s) {', '.join(unknown)}; "
                f"known: {', '.join(known)}")
        values = {}
        for name, f in known.items():
            if name not in data:
                if f.default_factory is not dataclasses.MISSING:
                    continue
                if f.default is dataclasses.MISSING and name in may_be_unknown:
                    values[name] = None
                    continue
                if f.default is dataclasses.MISSING:
                    raise ParameterError(
                        f"{section}.{name}: missing ({f.metadata.get('doc', '')}, "
                        f"{f.metadata.get('unit', '')})")
                continue
            values[name] = _check(f, data[name], f"{section}.{name}")
        obj = cls(**values)
        obj._check_relations(section)
        return obj

    def _check_relations(self, section: str) -> None:
        """Cross-field rules; subclasses override."""

    def to_mapping(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)
                if getattr(self, f.name) is not None}

    def replace(self, **changes):
        """A copy with ``changes`` applied and validated again."""
        data = self.to_mapping()
        data.update(changes)
        return type(self).from_mapping(data, type(self).__name__)


def _check(f: dataclasses.Field, value: Any, where: str):
    rule = f.metadata.get("rule", "any")
    unit = f.metadata.get("unit", "")
    if rule == "int>0":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise ParameterError(f"{where}: must be a positive integer, got {value!r}")
        if value <= 0:
            raise ParameterError(f"{where}: must be a positive integer, got {value!r}")
        return int(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where}: must be a number [{unit}], got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{where}: must be finite [{unit}], got {value!r}")
    if rule == ">0" and not value > 0:
        raise ParameterError(f"{where}: must be > 0 [{unit}] (non-physical value {value!r})")
    if rule == ">=0" and not value >= 0:
        raise ParameterError(f"{where}: must be >= 0 [{unit}] (non-physical value {value!r})")
    return value


#: copper resistance temperature coefficient at 20 degC [1/K] (the DC winding's default)
ALPHA_COPPER_DC = 3.93e-3


@dataclass(frozen=True)
class DCMachineParams(_Validated):
    """Separately/permanently excited DC machine (seed 002, eqs. (1)-(2)).

    ``v_a = R_w i_a + L di_a/dt + Ke omega_m``;
    ``J domega_m/dt = Kt i_a - B omega_m - T_friction - T_load``.

    Optional winding thermal network (issue 5, "winding-resistance drift with temperature
    through a thermal network"; first-order, the stator node of seed 000 eq. (2) with the
    resistance law of its §III.A): ``C_w dtheta_w/dt = R_w i_a^2 - G_wa theta_w``,
    ``R_w = R (1 + alpha_cu theta_w)``, ``theta_w`` the winding temperature rise over the
    start (ambient) temperature [K]. Off (``R_w = R``) unless ``C_w`` and ``G_wa`` are given.
    """

    R: float = _param("ohm", ">0", "armature resistance")
    L: float = _param("H", ">0", "armature inductance")
    Ke: float = _param("V s/rad", ">0", "back-EMF constant")
    Kt: float = _param("N m/A", ">0", "torque constant")
    J: float = _param("kg m^2", ">0", "rotor inertia (motor + coupling + load machine)")
    B: float = _param("N m s/rad", ">=0", "viscous friction coefficient")
    T_coulomb: float = _param("N m", ">=0", "Coulomb (sliding) friction torque", 0.0)
    T_static: float = _param("N m", ">=0", "static (breakaway) friction torque, >= T_coulomb", 0.0)
    # winding thermal network (optional; absent = R constant, the seed's model)
    C_w: float | None = _param("J/K", ">0", "winding heat capacity of the first-order winding thermal "
                               "network; R is the resistance at the start (ambient) temperature", None)
    G_wa: float | None = _param("W/K", ">=0", "winding-to-ambient thermal conductance (with C_w)", None)
    alpha_cu: float | None = _param("1/K", ">=0", "copper resistance temperature coefficient (with C_w; "
                                    f"default {ALPHA_COPPER_DC})", None)

    def _check_relations(self, section: str) -> None:
        if self.T_static and self.T_static < self.T_coulomb:
            raise ParameterError(
                f"{section}.T_static: breakaway torque {self.T_static} N m must be >= "
                f"T_coulomb {self.T_coulomb} N m (or 0 to mean equal)")
        if (self.C_w is None) != (self.G_wa is None):
            raise ParameterError(
                f"{section}: the winding thermal network needs both C_w [J/K] and G_wa [W/K] "
                f"(got C_w = {self.C_w!r}, G_wa = {self.G_wa!r})")
        if self.alpha_cu is not None and self.C_w is None:
            raise ParameterError(f"{section}.alpha_cu: given without the winding thermal network "
                                 f"(C_w, G_wa), where it would have no effect")

    @property
    def thermal(self) -> bool:
        """The winding thermal network is on (``C_w`` and ``G_wa`` given)."""
        return self.C_w is not None

    @property
    def alpha_w(self) -> float:
        """Copper temperature coefficient the thermal network uses [1/K] (``alpha_cu`` or
        the default :data:`ALPHA_COPPER_DC`)."""
        return ALPHA_COPPER_DC if self.alpha_cu is None else self.alpha_cu

    @property
    def T_breakaway(self) -> float:
        """Breakaway torque [N m]: ``T_static`` if given, else ``T_coulomb``."""
        return max(self.T_static, self.T_coulomb)


@dataclass(frozen=True)
class RatedValues(_Validated):
    """Nameplate values; the protection uses ``I`` and ``omega``.

    A nameplate carries more than a tool uses (contract: "``rated:`` is nameplate data and
    may carry more keys"): ``P``, ``f``, ``cos_phi`` and ``eta`` are checked; any other key
    is kept as given in :attr:`other` (and written back by :meth:`to_mapping`), for a tool to
    report, never refused.
    """

    T: float | None = _param("N m", ">0", "rated torque", None)
    I: float | None = _param("A", ">0", "rated current (DC: armature current; AC: see I_rms / I_peak)", None)
    I_rms: float | None = _param("A", ">0", "rated phase current, rms (AC machines)", None)
    I_peak: float | None = _param("A", ">0", "rated phase-current amplitude = |i_dq| (AC machines)", None)
    V: float | None = _param("V", ">0", "rated voltage", None)
    omega: float | None = _param("rad/s", ">0", "rated (or no-load) speed", None)
    P: float | None = _param("W", ">0", "rated (shaft) power", None)
    f: float | None = _param("Hz", ">0", "rated supply frequency (AC machines)", None)
    cos_phi: float | None = _param("-", ">0", "rated power factor (<= 1)", None)
    eta: float | None = _param("-", ">0", "rated efficiency (<= 1)", None)
    #: nameplate keys no tool of the rig interprets, as given (name -> value)
    other: Mapping[str, Any] = field(default_factory=dict, metadata={"rule": "kept", "doc": "other nameplate keys"})

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, section: str, may_be_unknown=()):
        data = dict(data or {})
        known = {f.name for f in fields(cls)} - {"other"}
        other = {k: data.pop(k) for k in sorted(set(data) - known, key=str)}
        for k, v in other.items():
            if isinstance(v, (dict, list)):
                raise ParameterError(f"{section}.{k}: a nameplate value must be a number or text, got {v!r}")
        obj = super().from_mapping(data, section)
        object.__setattr__(obj, "other", other)
        return obj

    def _check_relations(self, section: str) -> None:
        for name in ("cos_phi", "eta"):
            v = getattr(self, name)
            if v is not None and v > 1.0:
                raise ParameterError(f"{section}.{name}: must be <= 1, got {v!r}")

    def to_mapping(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name != "other" and getattr(self, f.name) is not None}
        out.update(self.other)
        return out


@dataclass(frozen=True)
class ConverterParams(_Validated):
    """Voltage-source converter on a DC link (average model over a PWM period)."""

    V_dc: float = _param("V", ">0", "DC-link voltage; output limited to +-V_dc (H-bridge)", 400.0)
    f_pwm: float = _param("Hz", ">0", "switching frequency", 10000.0)
    dead_time: float = _param("s", ">=0", "inverter dead time", 0.0)
    V_device: float = _param("V", ">=0", "device forward voltage drop", 0.0)


@dataclass(frozen=True)
class SensorParams(_Validated):
    """Current ADC and incremental encoder models."""

    encoder_cpr: int = _param("counts/rev", "int>0", "encoder counts per revolution (after quadrature)", 4096)
    adc_bits: int = _param("bit", "int>0", "current ADC resolution", 12)
    adc_range: float = _param("A", ">0", "current ADC full scale (+-adc_range)", 20.0)
    current_noise: float = _param("A", ">=0", "current sensor noise, standard deviation", 0.01)
    current_offset: float = _param("A", "any", "current sensor offset", 0.0)
    current_gain: float = _param("-", ">0", "current sensor gain (1 = exact)", 1.0)
    speed_window: float = _param("s", ">0", "encoder speed estimate: position difference over this window", 1.0e-3)


@dataclass(frozen=True)
class LoadParams(_Validated):
    """Torque-controlled load machine (dynamo) coupled to the shaft."""

    tau: float = _param("s", ">0", "load machine torque-loop time constant", 1.0e-3)
    T_max: float = _param("N m", ">0", "load machine torque limit", 10.0)


@dataclass(frozen=True)
class InductionMachineParams(_Validated):
    """Squirrel-cage induction machine, T-equivalent circuit per phase (contract keys).

    Stator ``Rs``, rotor ``Rr`` (referred to the stator), leakage ``Lls``/``Llr``,
    magnetising ``Lm``; ``Ls = Lls + Lm``, ``Lr = Llr + Lm``. Resistances at the reference
    temperature ``T_ref``; ``p`` pole pairs.
    """

    Rs: float = _param("ohm", ">0", "stator resistance per phase at T_ref")
    Rr: float = _param("ohm", ">0", "rotor resistance per phase referred to the stator, at T_ref")
    Lls: float = _param("H", ">0", "stator leakage inductance")
    Llr: float = _param("H", ">0", "rotor leakage inductance referred to the stator")
    Lm: float = _param("H", ">0", "magnetising inductance")
    p: int = _param("-", "int>0", "pole pairs")
    J: float = _param("kg m^2", ">0", "inertia of the rotor and coupled load machine")
    B: float = _param("N m s/rad", ">=0", "viscous friction coefficient")
    T_coulomb: float = _param("N m", ">=0", "Coulomb (sliding) friction torque", 0.0)
    T_static: float = _param("N m", ">=0", "static (breakaway) friction torque, >= T_coulomb", 0.0)
    T_ref: float = _param("degC", "any", "temperature at which Rs and Rr are given", 20.0)

    @property
    def Ls(self) -> float:
        return self.Lls + self.Lm

    @property
    def Lr(self) -> float:
        return self.Llr + self.Lm

    @property
    def T_breakaway(self) -> float:
        return max(self.T_static, self.T_coulomb)


@dataclass(frozen=True)
class PMSMParams(_Validated):
    """Permanent-magnet synchronous machine in the rotor (dq) frame (contract keys).

    ``psi_pm`` is the fundamental magnet flux linkage (amplitude-invariant), ``p`` pole
    pairs, ``Ns`` stator slots (cogging orders are multiples of the slot count per
    mechanical revolution).
    """

    R: float = _param("ohm", ">0", "stator resistance per phase")
    Ld: float = _param("H", ">0", "d-axis inductance")
    Lq: float = _param("H", ">0", "q-axis inductance")
    psi_pm: float = _param("V s", ">0", "magnet flux linkage (fundamental)")
    p: int = _param("-", "int>0", "pole pairs")
    J: float = _param("kg m^2", ">0", "inertia of the rotor and coupled load machine")
    B: float = _param("N m s/rad", ">=0", "viscous friction coefficient")
    Ns: int | None = _param("-", "int>0", "stator slots", None)
    T_coulomb: float = _param("N m", ">=0", "Coulomb (sliding) friction torque", 0.0)


def rated_current_amplitude(spec) -> float | None:
    """Rated current as the protection measures it [A]: the armature current of a DC
    machine, the amplitude of the phase current (= |i_dq|, amplitude-invariant) of an AC
    machine -- from ``I_peak``, else ``sqrt(2) I_rms``, else ``I`` as given."""
    r = spec.rated
    if spec.machine == "dc":
        return r.I
    if r.I_peak is not None:
        return r.I_peak
    if r.I_rms is not None:
        return math.sqrt(2.0) * r.I_rms
    return r.I


MACHINE_TYPES: dict[str, type] = {"dc": DCMachineParams, "induction": InductionMachineParams,
                                  "pmsm": PMSMParams}


@dataclass(frozen=True)
class RecordingTiming(_Validated):
    """What a sidecar's ``timing:`` block says about a recording's timing (contract, "CSV
    recordings"). A property of the recording, not of the machine: what it does not give, a
    tool estimates from the recording."""

    control_period: float | None = _param("s", ">0", "the drive's control period", None)
    voltage_ref_delay: float | None = _param(
        "periods", ">=0", "control periods from a row's sample instant to the start of the "
        "application of that row's voltage reference (0: applied at once)", None)
    speed_filter_tau: float | None = _param("s", ">=0", "first-order lag of omega_m behind the true speed", None)
    current_filter_tau: float | None = _param("s", ">=0", "first-order lag of the logged currents", None)

    def _check_relations(self, section: str) -> None:
        if self.voltage_ref_delay is not None and self.voltage_ref_delay > 4.0:
            raise ParameterError(f"{section}.voltage_ref_delay: {self.voltage_ref_delay!r} control periods; "
                                 f"a drive applies its reference within a few periods (0..4)")


@dataclass(frozen=True)
class MachineSpec:
    """A complete machine description: type, parameters and its surroundings."""

    machine: str
    parameters: Any
    rated: RatedValues
    converter: ConverterParams
    sensors: SensorParams
    load: LoadParams
    name: str = ""
    description: str = ""
    #: parameters the source did not give because nobody measured them (``None`` in
    #: :attr:`parameters`; only with ``machine_from_mapping(..., partial=True)``)
    unknown: tuple[str, ...] = ()

    @property
    def electrical_known(self) -> bool:
        """Every electrical parameter is given (the electrical equations can be evaluated)."""
        return not any(k in ELECTRICAL_PARAMETERS.get(self.machine, ()) for k in self.unknown)

    def to_mapping(self) -> dict[str, Any]:
        """The YAML-ready mapping, keys as in the contract sidecar."""
        out = {"machine": self.machine, "parameters": self.parameters.to_mapping()}
        if self.name:
            out["name"] = self.name
        if self.description:
            out["description"] = self.description
        for key in ("rated", "converter", "sensors", "load"):
            out[key] = getattr(self, key).to_mapping()
        return out

    def replace_parameters(self, **changes) -> "MachineSpec":
        return dataclasses.replace(self, parameters=self.parameters.replace(**changes))


_SPEC_KEYS = {"machine", "parameters", "rated", "converter", "sensors", "load", "name", "description"}

#: the electrical parameters a current-controlled drive's sidecar may leave out (contract, "CSV
#: recordings": it needs only what the mechanical path uses: dc Kt, J, B; pmsm psi_pm, p, J, B)
ELECTRICAL_PARAMETERS = {"dc": ("R", "L", "Ke"), "pmsm": ("R", "Ld", "Lq")}


def machine_from_mapping(data: Mapping[str, Any], source: str = "<mapping>",
                         partial: bool = False) -> MachineSpec:
    """Validate a machine mapping (the contract's sidecar keys) into a :class:`MachineSpec`.

    ``partial``: the mapping describes a recorded machine, not a plant to simulate: the
    electrical parameters (:data:`ELECTRICAL_PARAMETERS`) may be absent (unknown, listed in
    :attr:`MachineSpec.unknown`); everything the mechanical path needs is still required.
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: a machine file must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - _SPEC_KEYS)
    if unknown:
        raise ParameterError(f"{source}: unknown section(s) {', '.join(unknown)}; "
                             f"known: {', '.join(sorted(_SPEC_KEYS))}")
    kind = data.get("machine")
    if kind not in MACHINE_TYPES:
        raise ParameterError(f"{source}: machine must be one of {', '.join(MACHINE_TYPES)}, got {kind!r}")
    may_be_unknown = ELECTRICAL_PARAMETERS.get(kind, ()) if partial else ()
    params = MACHINE_TYPES[kind].from_mapping(data.get("parameters"), f"{source}: parameters",
                                              may_be_unknown=may_be_unknown)
    unknown_params = tuple(k for k in may_be_unknown if getattr(params, k) is None)
    return MachineSpec(
        machine=kind,
        parameters=params,
        rated=RatedValues.from_mapping(data.get("rated"), f"{source}: rated"),
        converter=ConverterParams.from_mapping(data.get("converter"), f"{source}: converter"),
        sensors=SensorParams.from_mapping(data.get("sensors"), f"{source}: sensors"),
        load=LoadParams.from_mapping(data.get("load"), f"{source}: load"),
        name=str(data.get("name", "")),
        description=str(data.get("description", "")),
        unknown=unknown_params,
    )


def builtin_machines() -> list[str]:
    """Names of the machine files shipped with the rig."""
    return sorted(p.stem for p in MACHINE_DIR.glob("*.yaml"))


def load_machine(name_or_path: str | Path, partial: bool = False) -> MachineSpec:
    """Load a machine by built-in name (see :func:`builtin_machines`) or YAML path
    (``partial``: a recorded machine, see :func:`machine_from_mapping`)."""
    import yaml

    path = Path(name_or_path)
    if not path.suffix:
        candidate = MACHINE_DIR / f"{name_or_path}.yaml"
        if not candidate.exists():
            raise ParameterError(
                f"unknown machine {str(name_or_path)!r}; built-in: {', '.join(builtin_machines())} "
                f"(or give a path to a .yaml file)")
        path = candidate
    if not path.exists():
        raise ParameterError(f"machine file {path} does not exist")
    try:
        data = _yaml_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML ({exc})") from None
    if partial and isinstance(data, Mapping):
        data = {k: v for k, v in data.items() if k != "timing"}   # a sidecar used as the model
    spec = machine_from_mapping(data, str(path), partial=partial)
    if not spec.name:
        spec = dataclasses.replace(spec, name=path.stem)
    return spec


def dump_machine(spec: MachineSpec) -> str:
    """YAML text of ``spec`` (loadable by :func:`load_machine`)."""
    import yaml

    return yaml.safe_dump(spec.to_mapping(), sort_keys=False)


def load_machine_with_overrides(name_or_path: str | Path, overrides: str | Mapping | None = None) -> MachineSpec:
    """Load a machine and overlay ``overrides`` (mapping or JSON/YAML text of sections).

    ``{"parameters": {"J": 1.5e-4}, "sensors": {"current_noise": 0.0}}`` changes two values
    and validates the result like a file (a detuned nominal model or a modified truth).
    """
    import yaml

    spec = load_machine(name_or_path)
    if overrides is None or (isinstance(overrides, str) and not overrides.strip()):
        return spec
    if isinstance(overrides, str):
        try:
            overrides = _yaml_load(overrides)
        except yaml.YAMLError as exc:
            raise ParameterError(f"machine overrides: not valid JSON/YAML ({exc})") from None
    if not isinstance(overrides, Mapping):
        raise ParameterError(f"machine overrides: must be a mapping of sections, got {overrides!r}")
    data = spec.to_mapping()
    for section, values in overrides.items():
        if section in ("name", "description", "machine"):
            data[section] = values
            continue
        if section not in _SPEC_KEYS:
            raise ParameterError(f"machine overrides: unknown section {section!r}; "
                                 f"known: {', '.join(sorted(_SPEC_KEYS))}")
        if not isinstance(values, Mapping):
            raise ParameterError(f"machine overrides.{section}: must be a mapping")
        merged = dict(data.get(section) or {})
        merged.update(values)
        data[section] = merged
    return machine_from_mapping(data, f"{spec.name} with overrides")
