"""The composed induction-motor drive plant: inverter + IM + thermal + deep bar + load + sensors.

One call of :meth:`IMDrivePlant.step` is one control period ``t_k -> t_{k+1}`` (architecture,
"lockstep" step 5), the same shape as :class:`drive_plant.dc_plant.DCDrivePlant`. Within it:

1. **Parameters of the period.** The stator resistance ``Rs(theta_s)`` (copper) and the
   rotor resistance and leakage ``Rr, Llr`` are held over the period. They are computed at
   ``t_k`` from the temperatures (thermal network, updated every thermal period) and, with
   the deep-bar rotor, from the slip frequency at ``t_k``
   (:class:`~drive_plant.deep_bar.DeepBarRotor`, which also applies the aluminium law). The
   slip frequency comes from the state without any differentiation. The rotor-flux vector
   turns at ``omega_psi = Im(conj(psi_r) dpsi_r/dt) / |psi_r|^2`` and the rotor equation
   gives ``omega_slip = omega_psi - p omega_m = -Rr (psi_r x i_r) / |psi_r|^2``. At the
   ``t_0`` standstill, where ``|psi_r| ~ 0`` and the slip frequency is undefined, the
   previous value is held (initially 0 Hz: the DC values).
2. **Inverter** (:class:`ThreePhaseInverter`, average model over the period, two-level VSI
   on the DC link ``V_dc``). The zero-sequence part of ``(va*, vb*, vc*)`` is removed, since
   the star machine has an isolated neutral and the inverter's common mode is free. The
   remaining space vector is limited, at constant angle, to what the two-level bridge can
   realise as a period average: with overmodulation (the IM rig's default) the hexagon of
   the six active vectors, every line-to-line voltage within ``+-V_dc`` (radius ``2/3 V_dc``
   at the vertices, ``V_dc/sqrt(3)`` at the side centres); without it the linear range
   ``|v_s| <= V_dc / sqrt(3)`` (the circle inscribed in the hexagon). An optional
   per-leg dead-time and device-drop error ``-sign(i_x) (t_d f_pwm V_dc + V_device)`` is
   added, using the sign of each phase current at ``t_k``. The sum is limited again.
3. **Gate blocking** (``enable=False`` or a refused command) is modelled as *the stator
   opened by the diodes*. With all six devices off, a phase current can only flow through
   the freewheel diodes, against the DC link, which quenches it in
   ``sigma Ls |i_s| / V_dc``: about 0.3 ms at rated current, a few periods. The model
   quenches it at the start of the period: the stator current is set to zero. The rotor
   flux linkage ``psi_r`` is continuous (the cage is a closed circuit), so
   ``psi_s = (Lm/Lr) psi_r``, and the released leakage energy goes to the DC link. Over the
   rest of the period the stator stays open (``i_s = 0``). The rotor flux then decays with
   ``Lr/Rr`` while the stator terminals carry the open-circuit EMF. ``T_e = 3/2 p psi_s x
   i_s = 0``, and the shaft coasts under friction and the load machine. The open stator is
   integrated by holding the period-average EMF ``(Lm/Lr) psi_r0 (e^{lambda dt} - 1)/dt``
   (``lambda = -Rr/Lr + j p omega_m``), which is exact for a constant speed, and projecting
   ``i_s`` back to exactly 0 at ``t_{k+1}``. The reported ``v_abc`` is that EMF; the quench
   impulse is not included. Limitation: above about 1.07 x synchronous speed at full flux,
   the line EMF exceeds ``V_dc`` and a real diode bridge would brake the rotor flux into the
   link. That is not modelled (open stator throughout).
4. **Load machine** (:class:`~drive_plant.load_machine.LoadMachine`): a first-order lag on
   the torque command, handed to the motor integrator as an exponential segment.
5. **Motor** (:class:`~drive_plant.induction_motor.InductionMotor`): RK4 substeps with
   stick/slip friction events.
6. **Thermal network** (:class:`~drive_plant.thermal.ThermalNetwork`, exact step). It
   advances every thermal period (default 0.1 s, rounded to whole control periods) with
   the losses averaged over that period: the mean ``|i_s|^2``; the mean rotor Joule loss
   expressed as an equivalent ``|i_r|^2`` at the DC resistance, so the deep-bar rise of
   ``Rr`` heats the cage; and the mean iron losses, through the equivalent frequencies
   ``omega_eq`` with ``k_H omega_eq + k_F omega_eq^2`` = mean loss. The mean ``|omega_m|``
   sets the conductances. The iron losses are thermal only; the electrical model has no
   core-loss branch, as in seed 000.
7. **Sensors**, sampled at ``t_{k+1}``. Three current ADCs (16 bit, noise from the plant's
   own ``numpy.random.default_rng(seed)``, shared gain/offset) measure ``ia, ib, ic``. The
   incremental encoder has the machine file's counts per revolution. The temperatures are
   reported true (no sensor model).

As in the DC plant, the samples at ``t_k`` are taken once when the plant reaches ``t_k``, so
:meth:`IMDrivePlant.measure` may be called any number of times.

Phase quantities: amplitude-invariant Clarke transform, ``i_alpha = ia``,
``i_beta = (ib - ic)/sqrt(3)``; back: ``ia = i_alpha``,
``ib = -i_alpha/2 + sqrt(3)/2 i_beta``, ``ic = -i_alpha/2 - sqrt(3)/2 i_beta``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import DeepBarRotorParams, LadderParams, ThermalParams
from drive_core.machines import ConverterParams, InductionMachineParams, MachineSpec
from drive_core.transforms import clarke, inverse_clarke  # noqa: F401 - re-exported

from .deep_bar import DeepBarRotor
from .induction_motor import InductionMotor, default_substeps
from .load_machine import LoadMachine
from .sensors import CurrentADC, IncrementalEncoder
from .thermal import ThermalNetwork, resistance

SQRT3 = math.sqrt(3.0)
_S32 = 0.5 * SQRT3
_TWO_PI = 2.0 * math.pi
#: below this rotor-flux magnitude [V s] the slip frequency is undefined (previous value held)
_PSI_MIN = 1.0e-3


class ThreePhaseInverter:
    """Average model of a two-level three-phase voltage-source inverter (module docstring).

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
        if self.overmodulation:
            # largest line-to-line voltage |v_ab|, |v_bc|, |v_ca| of the vector (hexagon)
            h = _S32 * vb
            span = max(abs(1.5 * va - h), abs(SQRT3 * vb), abs(1.5 * va + h))
            if span > self.V_dc:
                k = self.V_dc / span
                return va * k, vb * k
            return va, vb
        m2 = va * va + vb * vb
        vm = self.v_max
        if m2 > vm * vm:
            k = vm / math.sqrt(m2)
            return va * k, vb * k
        return va, vb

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
class IMMeasurement:
    """What the drive's sensors report at ``t_ns``.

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
    T_stator, T_rotor : float
        Stator and rotor temperatures [degC].
    """

    t_ns: int
    i_abc: tuple
    v_abc: tuple
    theta_m: float
    omega_m: float
    T_stator: float
    T_rotor: float


@dataclass(frozen=True)
class IMTruth:
    """The plant's true state at ``t_ns`` (tests, metrics, plots; not for control).

    Attributes
    ----------
    t_ns : int
    i_abc : (float, float, float)
        True phase currents [A].
    i_s, psi_s, psi_r : (float, float)
        Stator current [A], stator and rotor flux linkage [V s] space vectors (alpha, beta).
    omega_m, theta_m : float
        Speed [rad/s], angle [rad].
    T_e, T_L : float
        Electromagnetic and load-machine torque [N m].
    v_abc : (float, float, float)
        Applied average phase voltages over the previous period [V].
    blocked : bool
        The gates were blocked in the previous period.
    T_stator, T_rotor : float
        Temperatures [degC].
    Rs, Rr, Llr : float
        Parameters in effect from ``t_ns`` on (used over the next period) [ohm, ohm, H].
    f_slip : float
        Slip frequency at ``t_ns`` [Hz] (signed; what the deep-bar model sees).
    """

    t_ns: int
    i_abc: tuple
    i_s: tuple
    psi_s: tuple
    psi_r: tuple
    omega_m: float
    theta_m: float
    T_e: float
    T_L: float
    v_abc: tuple
    blocked: bool
    T_stator: float
    T_rotor: float
    Rs: float
    Rr: float
    Llr: float
    f_slip: float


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


def _finite(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise ParameterError(f"im_plant: {name} must be a finite number, got {value!r}")
    return float(value)


class IMDrivePlant:
    """Composed induction-motor drive plant (truth model) stepping one control period at a time.

    Parameters
    ----------
    spec : MachineSpec
        A ``machine: induction`` description (parameters, converter, sensors, load).
    dt : float
        Control period [s], > 0; used as ``dt_ns = round(dt * 1e9)`` ns.
    seed : int
        Seed of the plant's ``numpy.random.default_rng`` (current-sensor noise).
    substeps : int, optional
        RK4 substeps per period; default
        :func:`~drive_plant.induction_motor.default_substeps` (3 at 100 us).
    omega0 : float
        Initial speed [rad/s] (fluxes, angle and load torque start at 0).
    thermal : bool
        Run the thermal network. False holds both temperatures at ``ambient``, with the
        resistances at that temperature.
    deep_bar : bool
        Rotor resistance and leakage follow the slip frequency (ladder fit). False uses the
        DC ``Rr(theta_r)`` and the machine file's ``Llr``.
    ambient : float
        Ambient temperature [degC]; also the initial temperature of both nodes.
    thermal_period : float
        Thermal step [s] (rounded to a whole number >= 1 of control periods).
    thermal_params : ThermalParams, optional
        Thermal network (default: the rig machine's :class:`ThermalParams`).
    ladder, rotor_params : LadderParams, DeepBarRotorParams, optional
        Deep-bar ladder and bar shares (defaults: the stored fit).
    overmodulation : bool
        The inverter realises the whole hexagon (default True; see
        :class:`ThreePhaseInverter`): on the rig's 556 V link the linear range
        ``V_dc/sqrt(3)`` = 321 V is below the 326.6 V rated phase peak of the 400 V motor.

    Raises
    ------
    ParameterError
        For a non-induction spec or bad numbers.
    """

    def __init__(self, spec: MachineSpec, dt: float, seed: int = 0, substeps: int | None = None,
                 omega0: float = 0.0, thermal: bool = True, deep_bar: bool = True,
                 ambient: float = 20.0, thermal_period: float = 0.1,
                 thermal_params: ThermalParams | None = None, ladder: LadderParams | None = None,
                 rotor_params: DeepBarRotorParams | None = None, overmodulation: bool = True):
        if not isinstance(spec, MachineSpec):
            raise ParameterError(f"im_plant: spec must be a MachineSpec, got {type(spec).__name__}")
        if spec.machine != "induction" or not isinstance(spec.parameters, InductionMachineParams):
            raise ParameterError(f"im_plant: needs an 'induction' machine, got {spec.machine!r}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or not dt > 0:
            raise ParameterError(f"im_plant: dt must be a finite number > 0 s, got {dt!r}")
        dt_ns = round(dt * 1e9)
        if dt_ns < 1:
            raise ParameterError(f"im_plant: dt must be at least 1 ns, got {dt!r} s")
        P = spec.parameters
        if substeps is None:
            substeps = default_substeps(P, dt_ns * 1e-9)
        elif (isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer))
              or substeps < 1):
            raise ParameterError(f"im_plant: substeps must be an integer >= 1, got {substeps!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"im_plant: seed must be a non-negative integer, got {seed!r}")
        omega0 = _finite(omega0, "omega0")
        ambient = _finite(ambient, "ambient")
        thermal_period = _finite(thermal_period, "thermal_period")
        if not thermal_period > 0:
            raise ParameterError(f"im_plant: thermal_period must be > 0 s, got {thermal_period!r}")
        if thermal_params is None:
            thermal_params = ThermalParams()
        elif not isinstance(thermal_params, ThermalParams):
            raise ParameterError(f"im_plant: thermal_params must be ThermalParams, got "
                                 f"{type(thermal_params).__name__}")
        # the resistances of the machine file are given at its T_ref
        thermal_params = thermal_params.replace(T_ref=P.T_ref, T_ambient=ambient)

        self.spec = spec
        self.params = P
        self.dt_ns = int(dt_ns)
        self.dt = self.dt_ns * 1e-9
        self.substeps = int(substeps)
        self.seed = int(seed)
        self.use_thermal = bool(thermal)
        self.use_deep_bar = bool(deep_bar)
        self.ambient = ambient
        self.rng = np.random.default_rng(self.seed)
        self.motor = InductionMotor(P, omega_m=omega0)
        self.inverter = ThreePhaseInverter(spec.converter, overmodulation=overmodulation)
        self.load = LoadMachine(spec.load)
        self.thermal = ThermalNetwork(thermal_params, P.Rs, P.Rr)
        self.deep_bar = DeepBarRotor(P.Rr, P.Llr, ladder, rotor_params,
                                     alpha=thermal_params.alpha_r, T_ref=P.T_ref)
        # three phase-current channels drawing from the one generator, in the order a, b, c
        self.adcs = tuple(CurrentADC(spec.sensors, self.rng) for _ in range(3))
        self.encoder = IncrementalEncoder(spec.sensors, self.dt)
        self.thermal_steps = max(1, round(thermal_period / self.dt))
        self.thermal_period = self.thermal_steps * self.dt
        self._p = float(P.p)
        self._Lm = P.Lm
        self._k = 0
        self.t_ns = 0
        self._v_abc = (0.0, 0.0, 0.0)
        self._blocked = False
        self._f_slip = 0.0
        self._reset_thermal_sums()
        self._update_parameters()
        self._sample()

    # ----------------------------------------------------------- parameters
    def _slip_omega(self) -> float:
        """Slip angular frequency [rad/s] from the state (``-Rr psi_r x i_r / |psi_r|^2``)."""
        m = self.motor
        pra, prb = m.psi_ra, m.psi_rb
        n2 = pra * pra + prb * prb
        if n2 < _PSI_MIN * _PSI_MIN:
            return _TWO_PI * self._f_slip
        _, _, ira, irb = m.currents(Llr=self._Llr_state)
        return -self._Rr * (pra * irb - prb * ira) / n2

    def _update_parameters(self) -> None:
        """``Rs, Rr, Llr`` for the next period from the temperatures and the slip at ``t_k``."""
        th = self.thermal
        tp = th.params
        self.T_stator, self.T_rotor = th.theta_s, th.theta_r
        self._Rs = resistance(self.params.Rs, tp.alpha_s, th.theta_s, tp.T_ref)
        if not hasattr(self, "_Rr"):          # first call: DC values at the temperature
            self._Rr = resistance(self.params.Rr, tp.alpha_r, th.theta_r, tp.T_ref)
            self._Llr_state = self.params.Llr
        self._w_slip = self._slip_omega()     # with the parameters the state was computed with
        self._f_slip = self._w_slip / _TWO_PI
        if self.use_deep_bar:
            self._Rr, self._Llr = self.deep_bar(self._f_slip, th.theta_r)
        else:
            self._Rr = resistance(self.params.Rr, tp.alpha_r, th.theta_r, tp.T_ref)
            self._Llr = self.params.Llr
        self._Llr_state = self._Llr
        self.motor.Llr = self._Llr

    # ------------------------------------------------------------- thermal
    def _reset_thermal_sums(self) -> None:
        self._n_acc = 0
        self._acc_is = 0.0
        self._acc_ir = 0.0
        self._acc_Fs = 0.0
        self._acc_Fr = 0.0
        self._acc_w = 0.0

    def _accumulate_thermal(self) -> None:
        """Add this period's losses (state at ``t_{k+1}``, parameters of the period)."""
        m = self.motor
        isa, isb, ira, irb = m.currents(Llr=self._Llr)
        tp = self.thermal.params
        ws = abs(self._w_slip + self._p * m.omega_m)     # rotor-flux (stator) frequency
        wr = abs(self._w_slip)
        self._acc_is += isa * isa + isb * isb
        # rotor Joule loss of the AC resistance as an equivalent |i_r|^2 at the DC value
        Rr_dc = resistance(self.params.Rr, tp.alpha_r, self.thermal.theta_r, tp.T_ref)
        self._acc_ir += (ira * ira + irb * irb) * (self._Rr / Rr_dc)
        self._acc_Fs += tp.k_Hs * ws + tp.k_Fs * ws * ws
        self._acc_Fr += tp.k_Hr * wr + tp.k_Fr * wr * wr
        self._acc_w += abs(m.omega_m)
        self._n_acc += 1

    @staticmethod
    def _equivalent_frequency(kH: float, kF: float, P: float) -> float:
        """``omega >= 0`` with ``kH omega + kF omega^2 = P`` (loss-averaging frequency)."""
        if P <= 0.0:
            return 0.0
        if kF > 0.0:
            return 2.0 * P / (kH + math.sqrt(kH * kH + 4.0 * kF * P))
        return P / kH if kH > 0.0 else 0.0

    def _thermal_step(self) -> None:
        n = self._n_acc
        tp = self.thermal.params
        self.thermal.step(n * self.dt, self._acc_is / n, self._acc_ir / n,
                          self._equivalent_frequency(tp.k_Hs, tp.k_Fs, self._acc_Fs / n),
                          self._equivalent_frequency(tp.k_Hr, tp.k_Fr, self._acc_Fr / n),
                          self._acc_w / n, self.ambient)
        self._reset_thermal_sums()

    # ---------------------------------------------------------------- outputs
    def _sample(self) -> None:
        """Take the sensor samples at the current ``t_ns`` (once per period)."""
        m = self.motor
        isa, isb, _, _ = m.currents(Llr=self._Llr)
        ia, ib, ic = inverse_clarke(isa, isb)
        a, b, c = self.adcs
        self._i_meas = (a.sample(ia), b.sample(ib), c.sample(ic))
        self._theta_meas, self._omega_meas = self.encoder.sample(m.theta_m)

    def measure(self) -> IMMeasurement:
        """The sensor samples at ``t_ns`` (the same values however often called)."""
        return IMMeasurement(self.t_ns, self._i_meas, self._v_abc, self._theta_meas,
                             self._omega_meas, self.T_stator, self.T_rotor)

    def truth(self) -> IMTruth:
        """The true state at ``t_ns``."""
        m = self.motor
        isa, isb, _, _ = m.currents(Llr=self._Llr)
        return IMTruth(self.t_ns, inverse_clarke(isa, isb), (isa, isb), (m.psi_sa, m.psi_sb),
                       (m.psi_ra, m.psi_rb), m.omega_m, m.theta_m,
                       m.electromagnetic_torque(Llr=self._Llr), self.load.T_L, self._v_abc,
                       self._blocked, self.T_stator, self.T_rotor, self._Rs, self._Rr,
                       self._Llr, self._f_slip)

    # ------------------------------------------------------------------- step
    def _open_stator(self) -> None:
        """Quench the stator current: ``psi_s = (Lm/Lr) psi_r`` (``i_s = 0``, ``psi_r`` kept)."""
        m = self.motor
        k = self._Lm / (self._Lm + self._Llr)
        m.psi_sa = k * m.psi_ra
        m.psi_sb = k * m.psi_rb

    def step(self, v_abc_ref, T_load_cmd: float, enable: bool = True) -> str | None:
        """Advance ``t_k -> t_{k+1}``.

        Parameters
        ----------
        v_abc_ref : (float, float, float)
            Phase-to-neutral voltage references ``va*, vb*, vc*`` [V] for this period.
        T_load_cmd : float
            Load-machine torque command [N m] (positive opposes positive rotation).
        enable : bool
            Inverter gates enabled; False blocks them (stator opened, zero torque).

        Returns
        -------
        str or None
            A non-finite reference or load command is refused: the gates are blocked for
            this period, the command is not applied (the load machine keeps its previous
            command) and a message naming the refused input is returned; otherwise None.

        Raises
        ------
        InputError
            If ``v_abc_ref`` is not three numbers or ``T_load_cmd`` not a number.
        """
        v, T, enable, message = checked_command("im_plant.step", v_abc_ref, T_load_cmd, enable,
                                                self.t_ns, self.load.T_cmd)
        load = self.load
        T_L0 = load.T_L
        T_inf = load.limit(T)
        m = self.motor
        dt = self.dt
        Rs, Rr, Llr = self._Rs, self._Rr, self._Llr
        if enable:
            if self.inverter.dv_error:
                isa, isb, _, _ = m.currents(Llr=Llr)
                i_abc = inverse_clarke(isa, isb)
            else:
                i_abc = (0.0, 0.0, 0.0)
            va, vb = self.inverter.applied_vector(v, i_abc)
            m.advance(dt, va, vb, T_L0, Rs=Rs, Rr=Rr, Llr=Llr, substeps=self.substeps,
                      T_L_inf=T_inf, tau_L=load.tau)
        else:
            self._open_stator()
            # period-average open-circuit EMF (exact for constant speed), then re-project
            Lr = self._Lm + Llr
            lam = complex(-Rr / Lr, self._p * m.omega_m)
            psi_r0 = complex(m.psi_ra, m.psi_rb)
            x = lam * dt
            growth = (cmath_expm1(x) / dt) if abs(x) > 1e-12 else lam
            emf = (self._Lm / Lr) * psi_r0 * growth
            va, vb = emf.real, emf.imag
            m.advance(dt, va, vb, T_L0, Rs=Rs, Rr=Rr, Llr=Llr, substeps=self.substeps,
                      T_L_inf=T_inf, tau_L=load.tau)
            self._open_stator()
        self._v_abc = inverse_clarke(va, vb)
        load.advance(T_inf, dt)
        self._blocked = not enable
        self._k += 1
        self.t_ns = self._k * self.dt_ns
        if self.use_thermal:
            self._accumulate_thermal()
            if self._n_acc >= self.thermal_steps:
                self._thermal_step()
        self._update_parameters()
        if not enable:
            self._open_stator()          # i_s = 0 exactly with the new period's Llr
        self._sample()
        return message


def cmath_expm1(z: complex) -> complex:
    """``exp(z) - 1`` for a complex ``z`` without cancellation for small ``|z|``."""
    x, y = z.real, z.imag
    em1 = math.expm1(x)
    # exp(x) (cos y + j sin y) - 1 = em1 cos y - 2 sin^2(y/2) + j exp(x) sin y
    s = math.sin(0.5 * y)
    return complex(em1 * math.cos(y) - 2.0 * s * s, (em1 + 1.0) * math.sin(y))
