"""What the three-phase drive plants share: inverter, checked command, construction, samples.

:class:`~drive_plant.im_plant.IMDrivePlant` (seed 000) and
:class:`~drive_plant.pmsm_plant.PMSMDrivePlant` (seed 003) are one control period
``t_k -> t_{k+1}`` per :meth:`~ThreePhaseDrivePlant.step` (architecture, "lockstep" step 5)
around a different motor. Around it they are the same rig:

* the two-level voltage-source inverter, average model over the period
  (:class:`ThreePhaseInverter`: zero sequence removed, the space vector limited at
  constant angle to the circle ``V_dc/sqrt(3)`` or the hexagon, the per-leg dead-time and
  device-drop error ``-sign(i_x) (t_d f_pwm V_dc + V_device)``);
* the load machine (:class:`~drive_plant.load_machine.LoadMachine`), three phase-current
  ADCs drawing from the plant's own ``numpy.random.default_rng(seed)`` in the order a, b, c
  and the incremental encoder (:mod:`drive_plant.sensors`), built by
  :class:`ThreePhaseDrivePlant` after it has checked the spec and the numbers;
* the period's command checked by :func:`checked_command` (a non-finite one refused: gates
  blocked for the period, the load machine keeps its previous command);
* the samples at ``t_k`` taken once when the plant reaches ``t_k``
  (:class:`ThreePhaseMeasurement`, :meth:`ThreePhaseDrivePlant.measure`).

Phase quantities: amplitude-invariant Clarke transform (:func:`drive_core.transforms.clarke`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drive_core.errors import InputError, ParameterError
from drive_core.machines import ConverterParams, MachineSpec
from drive_core.transforms import clarke, inverse_clarke

from . import im_kernels as imk
from .load_machine import LoadMachine
from .sensors import CurrentADC, IncrementalEncoder

SQRT3 = math.sqrt(3.0)


class ThreePhaseInverter:
    """Average model of a two-level three-phase voltage-source inverter (module docstring;
    :mod:`drive_plant.im_plant` step 2 gives the details).

    Parameters
    ----------
    params : ConverterParams
        ``V_dc`` [V], ``f_pwm`` [Hz], ``dead_time`` [s], ``V_device`` [V].
    overmodulation : bool
        False (default): the average vector is limited to the linear range, the circle
        ``V_dc/sqrt(3)``. True: to the hexagon, every line-to-line voltage within ``+-V_dc``
        (SVPWM with overmodulation; the period average is exact, a rotating vector beyond
        the circle gets low-order harmonics).

    Attributes
    ----------
    V_dc : float
        DC-link voltage [V].
    v_max : float
        Linear-range limit of the space-vector magnitude, ``V_dc / sqrt(3)`` [V] (the
        smallest radius of the hexagon).
    dv_error : float
        Per-leg voltage error magnitude ``t_d f_pwm V_dc + V_device`` [V].
    """

    def __init__(self, params: ConverterParams, overmodulation: bool = False):
        if not isinstance(params, ConverterParams):
            raise ParameterError(f"inverter: expected ConverterParams, got {type(params).__name__}")
        self.params = params
        self.overmodulation = bool(overmodulation)
        self.V_dc = params.V_dc
        self.v_max = params.V_dc / SQRT3
        self.dv_error = params.dead_time * params.f_pwm * params.V_dc + params.V_device
        if self.dv_error >= self.v_max:
            raise ParameterError(
                f"converter.dead_time: voltage error t_d f_pwm V_dc + V_device = {self.dv_error:g} V "
                f"must be below V_dc/sqrt(3) = {self.v_max:g} V")

    def _limit(self, va: float, vb: float) -> tuple[float, float]:
        """The hexagon or circle limit (compiled: :func:`drive_plant.im_kernels.inverter_limit`)."""
        return imk.inverter_limit(float(va), float(vb), self.V_dc, self.overmodulation, self.v_max)

    def applied_vector(self, v_abc_ref, i_abc=(0.0, 0.0, 0.0)) -> tuple[float, float]:
        """Average stator voltage space vector ``(v_alpha, v_beta)`` [V] over a period.

        Parameters
        ----------
        v_abc_ref : (float, float, float)
            Phase-to-neutral references ``va*, vb*, vc*`` [V] (finite).
        i_abc : (float, float, float)
            Phase currents at the start of the period [A] (signs of the dead-time error).
        """
        va, vb = self._limit(*clarke(*v_abc_ref))
        if self.dv_error:
            e = self.dv_error
            ea, eb, ec = (-e if i > 0.0 else (e if i < 0.0 else 0.0) for i in i_abc)
            da, db = clarke(ea, eb, ec)
            va, vb = self._limit(va + da, vb + db)
        return va, vb

    def applied_voltage(self, v_abc_ref, i_abc=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
        """Average applied phase-to-neutral voltages ``(va, vb, vc)`` [V] (sum 0)."""
        return inverse_clarke(*self.applied_vector(v_abc_ref, i_abc))


@dataclass(frozen=True)
class ThreePhaseMeasurement:
    """What a three-phase drive's sensors report at ``t_ns`` (the machine's measurement
    class adds its rotor-side temperature).

    Attributes
    ----------
    t_ns : int
        Time of the sample [ns].
    i_abc : (float, float, float)
        Measured phase currents ``ia, ib, ic`` [A] (three ADCs).
    v_abc : (float, float, float)
        Phase-to-neutral voltages actually applied, average over the previous period [V]
        (the open-circuit EMF with the gates blocked; zeros at ``t_0``).
    theta_m : float
        Measured mechanical angle [rad], encoder-quantised, unwrapped.
    omega_m : float
        Measured speed [rad/s] (encoder, sliding window).
    T_stator : float
        Stator temperature [degC] (true, no sensor model).
    """

    t_ns: int
    i_abc: tuple
    v_abc: tuple
    theta_m: float
    omega_m: float
    T_stator: float


def _number(value, name: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name}: must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None


def checked_command(who: str, v_abc_ref, T_load_cmd, enable, t_ns: int, T_prev: float):
    """A three-phase plant's period command, checked: ``(v_abc, T_load, enable, message)``.

    ``v_abc_ref`` must be three numbers and ``T_load_cmd`` a number (else
    :class:`InputError` naming ``who``); a non-finite one is refused: the gates are blocked
    for this period, a non-finite load command is replaced by ``T_prev`` (the load machine
    keeps its previous command) and ``message`` names what was refused (else None).
    """
    try:
        n_ref = len(v_abc_ref)
    except TypeError:
        raise InputError(f"{who}: v_abc_ref must be three numbers, got {v_abc_ref!r}") from None
    if n_ref != 3:
        raise InputError(f"{who}: v_abc_ref must be three numbers, got {v_abc_ref!r}")
    v = tuple(_number(x, f"{who}: v_abc_ref[{i}]") for i, x in enumerate(v_abc_ref))
    T = _number(T_load_cmd, f"{who}: T_load_cmd")
    enable = bool(enable)
    message = None
    v_ok = all(math.isfinite(x) for x in v)
    if not (v_ok and math.isfinite(T)):
        refused = []
        if not v_ok:
            refused.append(f"v_abc_ref = {v!r} V")
        if not math.isfinite(T):
            refused.append(f"T_load_cmd = {T!r} N m")
        message = (f"refused non-finite {' and '.join(refused)} at t = {t_ns} ns: "
                   f"gates blocked for this period (zero torque), command not applied")
        enable = False
        if not math.isfinite(T):
            T = T_prev
    return v, T, enable, message


class ThreePhaseDrivePlant:
    """Base of the three-phase drive plants: checks the spec and the numbers and builds the
    inverter, load machine and sensors (module docstring); the subclass builds its motor
    and steps the period.

    Subclasses set :attr:`who` (the error prefix), :attr:`machine` and
    :attr:`params_type` (the spec's machine kind and parameter class) and
    :attr:`Measurement`, and implement :meth:`temperatures` and ``step``.

    Parameters
    ----------
    spec : MachineSpec
        A description of the subclass's ``machine`` kind (parameters, converter, sensors, load).
    dt : float
        Control period [s], > 0; used as ``dt_ns = round(dt * 1e9)`` ns.
    seed : int
        Seed of the plant's ``numpy.random.default_rng`` (current-sensor noise).
    substeps : int or None
        Integration substeps per period (None: the machine's default).
    overmodulation : bool
        The inverter realises the whole hexagon (:class:`ThreePhaseInverter`).

    Raises
    ------
    ParameterError
        For a spec of another machine or bad numbers (naming :attr:`who` and the parameter).
    """

    who = "three_phase_plant"
    machine = ""
    params_type: type = object
    Measurement: type = ThreePhaseMeasurement

    def __init__(self, spec: MachineSpec, dt: float, seed: int, substeps: int | None,
                 overmodulation: bool):
        who = self.who
        if not isinstance(spec, MachineSpec):
            raise ParameterError(f"{who}: spec must be a MachineSpec, got {type(spec).__name__}")
        if spec.machine != self.machine or not isinstance(spec.parameters, self.params_type):
            raise ParameterError(f"{who}: needs a{'n' if self.machine[:1] in 'aeiou' else ''} "
                                 f"'{self.machine}' machine, got {spec.machine!r}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or not dt > 0:
            raise ParameterError(f"{who}: dt must be a finite number > 0 s, got {dt!r}")
        dt_ns = round(dt * 1e9)
        if dt_ns < 1:
            raise ParameterError(f"{who}: dt must be at least 1 ns, got {dt!r} s")
        if substeps is not None and (isinstance(substeps, bool)
                                     or not isinstance(substeps, (int, np.integer)) or substeps < 1):
            raise ParameterError(f"{who}: substeps must be an integer >= 1, got {substeps!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"{who}: seed must be a non-negative integer, got {seed!r}")
        self.spec = spec
        self.params = spec.parameters
        self.dt_ns = int(dt_ns)
        self.dt = self.dt_ns * 1e-9
        self.substeps = None if substeps is None else int(substeps)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.inverter = ThreePhaseInverter(spec.converter, overmodulation=overmodulation)
        self.load = LoadMachine(spec.load)
        # three phase-current channels drawing from the one generator, in the order a, b, c
        self.adcs = tuple(CurrentADC(spec.sensors, self.rng) for _ in range(3))
        self.encoder = IncrementalEncoder(spec.sensors, self.dt)
        self._k = 0
        self.t_ns = 0
        self._v_abc = (0.0, 0.0, 0.0)
        self._blocked = False

    def _finite(self, value, name: str) -> float:
        """``value`` as a float, or a :class:`ParameterError` naming ``who: name``."""
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not math.isfinite(value):
            raise ParameterError(f"{self.who}: {name} must be a finite number, got {value!r}")
        return float(value)

    def _command(self, v_abc_ref, T_load_cmd, enable):
        """The period's command checked (:func:`checked_command`, refusals named
        ``<who>.step``; the load machine's previous command replaces a refused one)."""
        return checked_command(f"{self.who}.step", v_abc_ref, T_load_cmd, enable, self.t_ns,
                               self.load.T_cmd)

    # ---------------------------------------------------------------- outputs
    def temperatures(self) -> tuple[float, float]:
        """``(T_stator, T_rotor-side)`` [degC] reported with the samples."""
        raise NotImplementedError

    def measure(self) -> ThreePhaseMeasurement:
        """The sensor samples at ``t_ns`` (the same values however often called)."""
        return self.Measurement(self.t_ns, self._i_meas, self._v_abc, self._theta_meas,
                                self._omega_meas, *self.temperatures())
