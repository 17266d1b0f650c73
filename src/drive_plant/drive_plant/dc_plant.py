"""The composed DC drive plant: converter + DC machine + load machine + sensors.

One call of :meth:`DCDrivePlant.step` is one control period ``t_k -> t_{k+1}``
(architecture, "lockstep" step 5). Within it:

1. the converter turns the voltage reference into the average armature voltage
   (:class:`~drive_plant.converter.HBridgeConverter`), or, with the gates blocked, hands the
   diode-bridge terminal law to the motor integrator;
2. the load machine's torque follows its command through a first-order lag
   (:class:`~drive_plant.load_machine.LoadMachine`), as an exponential segment inside the
   period;
3. the DC machine (seed 002, eqs. (1)-(2), with Coulomb/static friction) is integrated with
   RK4 substeps and events (:class:`~drive_plant.dc_motor.DCMotor`), with the inertia of the
   period: the machine's ``J`` plus a flywheel the load side couples by a schedule
   (:class:`~drive_plant.load_machine.FlywheelCoupling`, ``J_extra_profile``; seed 001
   Fig. 9-24), set before the compiled period runs;
4. the winding thermal network, if the machine has one (``C_w``, ``G_wa``), advances the
   winding temperature rise by the period's Joule loss and sets the winding resistance of the
   next period (:func:`~drive_plant.plant_kernels.winding_advance`);
5. the sensors sample the new state at ``t_{k+1}``: current ADC (noise from the plant's own
   ``numpy.random.default_rng(seed)``) and incremental encoder.

The period itself is compiled, :func:`drive_plant.plant_kernels.dc_plant_period` (the same
kernel the fused composed run calls); this class validates, refuses and keeps the state.

The samples at ``t_k`` are taken once, when the plant reaches ``t_k`` (at construction and at
the end of each step), so :meth:`DCDrivePlant.measure` may be called any number of times per
period and the noise sequence depends only on the seed and the number of steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drive_core.errors import InputError, ParameterError
from drive_core.machines import DCMachineParams, MachineSpec

from .converter import HBridgeConverter
from .dc_motor import DCMotor, default_substeps
from .load_machine import FlywheelCoupling, LoadMachine
from .plant_kernels import dc_plant_period
from .sensors import CurrentADC, IncrementalEncoder


@dataclass(frozen=True)
class PlantMeasurement:
    """What the drive's sensors report at ``t_ns``.

    Attributes
    ----------
    t_ns : int
        Time of the sample [ns].
    i_a : float
        Measured armature current [A] (ADC model).
    v_a : float
        Armature voltage actually applied, average over the previous period [V]
        (0 at ``t_0``, before any period).
    theta_m : float
        Measured mechanical angle [rad], encoder-quantised, unwrapped.
    omega_m : float
        Measured speed [rad/s] (encoder, sliding window).
    torque_shaft : float or None
        Shaft torque sensor [N m]; None when the machine has none (the default).
    """

    t_ns: int
    i_a: float
    v_a: float
    theta_m: float
    omega_m: float
    torque_shaft: float | None = None


@dataclass(frozen=True)
class PlantTruth:
    """The plant's true state at ``t_ns`` (for tests, metrics and plots; not for control).

    Attributes
    ----------
    t_ns : int
        Time [ns].
    i_a, omega_m, theta_m : float
        Armature current [A], speed [rad/s], angle [rad].
    T_e : float
        Electromagnetic torque ``Kt i_a`` [N m].
    T_L : float
        Load-machine torque [N m] (positive opposes positive rotation).
    v_a : float
        Average armature voltage over the previous period [V].
    blocked : bool
        The gates were blocked in the previous period.
    J : float or None
        Inertia on the shaft over the next period [kg m^2] (the machine's ``J`` plus a
        coupled flywheel, :class:`~drive_plant.load_machine.FlywheelCoupling`).
    """

    t_ns: int
    i_a: float
    omega_m: float
    theta_m: float
    T_e: float
    T_L: float
    v_a: float
    blocked: bool
    J: float | None = None


def _number(value, name: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name}: must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None


class DCDrivePlant:
    """Composed DC drive plant (truth model) stepping one control period at a time.

    Parameters
    ----------
    spec : MachineSpec
        A ``machine: dc`` description (parameters, converter, sensors, load).
    dt : float
        Control period [s], > 0; used as ``dt_ns = round(dt * 1e9)`` ns, and the integration
        uses ``dt_ns * 1e-9`` so that time and state agree exactly.
    seed : int
        Seed of the plant's ``numpy.random.default_rng`` (sensor noise).
    substeps : int, optional
        RK4 substeps per period; default :func:`~drive_plant.dc_motor.default_substeps`
        (``h |lambda|_max <= 0.05``, 2 for the built-in machines at 100 us); computed for the
        machine's ``J``, which a flywheel only increases (slower mechanical poles).
    omega0, i0 : float
        Initial speed [rad/s] and armature current [A]; the angle starts at 0 rad and the
        load torque at 0 N m.
    J_extra_profile : str or mapping, optional
        Extra flywheel inertia [kg m^2] the load-machine side couples by this profile
        (:class:`~drive_plant.load_machine.FlywheelCoupling`; seed 001 Fig. 9-24); the
        inertia of period ``t_k -> t_{k+1}`` is ``J + J_extra(t_k)``. None or "": none.
    J_extra_coupling : str
        What the speed does at a coupling instant: ``"speed"`` (continuous, synchronised
        flywheel) or ``"momentum"`` (flywheel at rest, angular momentum conserved).
    thermal_speedup : float
        Divide the winding heat capacity ``C_w`` by this factor (>= 1; only with the
        machine's winding thermal network): a short run shows the heating of a long one.

    Raises
    ------
    ParameterError
        For a non-DC spec, a non-positive or non-finite ``dt``, a bad ``substeps`` or a
        non-finite initial state.
    """

    def __init__(self, spec: MachineSpec, dt: float, seed: int = 0, substeps: int | None = None,
                 omega0: float = 0.0, i0: float = 0.0, J_extra_profile=None,
                 J_extra_coupling: str = "speed", thermal_speedup: float = 1.0):
        if not isinstance(spec, MachineSpec):
            raise ParameterError(f"dc_plant: spec must be a MachineSpec, got {type(spec).__name__}")
        if spec.machine != "dc" or not isinstance(spec.parameters, DCMachineParams):
            raise ParameterError(f"dc_plant: needs a 'dc' machine, got {spec.machine!r}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or not dt > 0:
            raise ParameterError(f"dc_plant: dt must be a finite number > 0 s, got {dt!r}")
        dt_ns = round(dt * 1e9)
        if dt_ns < 1:
            raise ParameterError(f"dc_plant: dt must be at least 1 ns, got {dt!r} s")
        if substeps is None:
            substeps = default_substeps(spec.parameters, dt_ns * 1e-9, spec.load.tau)
        elif (isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer))
              or substeps < 1):
            raise ParameterError(f"dc_plant: substeps must be an integer >= 1, got {substeps!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"dc_plant: seed must be a non-negative integer, got {seed!r}")
        for name, value in (("omega0", omega0), ("i0", i0)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"dc_plant: {name} must be a finite number, got {value!r}")

        self.flywheel = (FlywheelCoupling(spec.parameters.J, J_extra_profile, J_extra_coupling)
                         if J_extra_profile not in (None, "") else None)
        self.spec = spec
        self.dt_ns = int(dt_ns)
        self.dt = self.dt_ns * 1e-9
        self.substeps = int(substeps)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.motor = DCMotor(spec.parameters, i_a=float(i0), omega_m=float(omega0),
                             thermal_speedup=thermal_speedup)
        self.converter = HBridgeConverter(spec.converter)
        self.load = LoadMachine(spec.load)
        self.adc = CurrentADC(spec.sensors, self.rng)
        self.encoder = IncrementalEncoder(spec.sensors, self.dt)
        self._Kt = spec.parameters.Kt
        self._k = 0
        self.t_ns = 0
        self._v_avg = 0.0
        self._blocked = False
        #: plant parameter vector of the compiled period (plant_kernels.PLANT_FIELDS)
        self.pp = np.array([self.dt, self.substeps, self.converter.V_dc, self.converter.dv_error,
                            self.load.tau, self.load.T_max], dtype=np.float64)
        self._sample()

    # ---------------------------------------------------------------- outputs
    def _sample(self) -> None:
        """Take the sensor samples at the current ``t_ns`` (once per period)."""
        m = self.motor
        self._i_meas = self.adc.sample(m.i_a)
        self._theta_meas, self._omega_meas = self.encoder.sample(m.theta_m)

    def measure(self) -> PlantMeasurement:
        """The sensor samples at ``t_ns`` (the same object values however often called)."""
        return PlantMeasurement(self.t_ns, self._i_meas, self._v_avg, self._theta_meas,
                                self._omega_meas, None)

    @property
    def winding_temperature_rise(self) -> float:
        """Winding temperature rise over ambient [K] (0 without the thermal network)."""
        return self.motor.theta_w

    def truth(self) -> PlantTruth:
        """The true state at ``t_ns``."""
        m = self.motor
        J = self.flywheel.inertia_at(self.t_ns * 1e-9) if self.flywheel is not None else m.params.J
        return PlantTruth(self.t_ns, m.i_a, m.omega_m, m.theta_m, self._Kt * m.i_a,
                          self.load.T_L, self._v_avg, self._blocked, J)

    # ------------------------------------------------------------------- step
    def step(self, v_ref: float, T_load_cmd: float, enable: bool = True) -> str | None:
        """Advance ``t_k -> t_{k+1}``.

        Parameters
        ----------
        v_ref : float
            Armature voltage reference [V] for this period.
        T_load_cmd : float
            Load-machine torque command [N m] (positive opposes positive rotation).
        enable : bool
            Converter gates enabled; False blocks them (zero torque, diodes freewheel).

        Returns
        -------
        str or None
            A non-finite ``v_ref`` or ``T_load_cmd`` is refused: the gates are blocked for
            this period (zero torque), the command is not applied (the load machine keeps
            its previous command) and a message naming the refused input is returned;
            otherwise None.

        Raises
        ------
        InputError
            If an input is not a number at all.
        """
        v = _number(v_ref, "dc_plant.step: v_ref")
        T = _number(T_load_cmd, "dc_plant.step: T_load_cmd")
        enable = bool(enable)
        message = None
        if not (math.isfinite(v) and math.isfinite(T)):
            message = refusal_message(v, T, self.t_ns)
            enable = False
            v = 0.0
            if not math.isfinite(T):
                T = self.load.T_cmd
        m = self.motor
        if self.flywheel is not None:
            self.flywheel.apply(m, self.t_ns * 1e-9)
        z = self.adc._normal() if self.adc.noise else 0.0
        enc = self.encoder
        (m.i_a, m.omega_m, m.theta_m, self.load.T_L, self.load.T_cmd, self._v_avg, n_ev,
         self._i_meas, self._theta_meas, self._omega_meas) = dc_plant_period(
            m.i_a, m.omega_m, m.theta_m, self.load.T_L, v, T, enable, z, m.pm, self.pp,
            self.adc.pa, enc.hist, enc.ring, enc.pe)
        m.n_events += n_ev
        self._blocked = not enable
        self._k += 1
        self.t_ns = self._k * self.dt_ns
        return message


def refusal_message(v_ref: float, T_load_cmd: float, t_ns: int) -> str:
    """What the plant says when it refuses a non-finite command at ``t_ns`` [ns]."""
    refused = []
    if not math.isfinite(v_ref):
        refused.append(f"v_ref = {v_ref!r} V")
    if not math.isfinite(T_load_cmd):
        refused.append(f"T_load_cmd = {T_load_cmd!r} N m")
    return (f"refused non-finite {' and '.join(refused)} at t = {t_ns} ns: "
            f"gates blocked for this period (zero torque), command not applied")
