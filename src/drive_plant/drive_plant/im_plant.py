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
2. **Inverter** (:class:`~drive_plant.three_phase_plant.ThreePhaseInverter`, average model over the period, two-level VSI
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

Compiled: one period is one call of :func:`drive_plant.im_kernels.im_plant_period` on the
flat state :data:`~drive_plant.im_kernels.PLANT_STATE` (:meth:`IMDrivePlant.kernel_state`);
:meth:`IMDrivePlant.step` validates the command, draws the ADC noise and calls it, as the
fused composed run (:mod:`drive_rig.fused_im`) does, so both give the same bits.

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
from drive_core.machines import InductionMachineParams, MachineSpec
from drive_core.transforms import clarke, inverse_clarke  # noqa: F401 - re-exported

from . import im_kernels as imk
from .deep_bar import DeepBarRotor
from .induction_motor import InductionMotor, default_substeps
from .sensors import _NOISE_BLOCK
from .thermal import ThermalNetwork, resistance
# re-exported: the inverter and the command check were defined here first
from .three_phase_plant import (ThreePhaseDrivePlant, ThreePhaseInverter,  # noqa: F401
                                ThreePhaseMeasurement, checked_command)

#: below this rotor-flux magnitude [V s] the slip frequency is undefined (previous value held)
_PSI_MIN = 1.0e-3


@dataclass(frozen=True)
class IMMeasurement(ThreePhaseMeasurement):
    """What the drive's sensors report at ``t_ns``
    (:class:`~drive_plant.three_phase_plant.ThreePhaseMeasurement`: ``t_ns, i_abc, v_abc,
    theta_m, omega_m, T_stator``) and the rotor temperature.

    Attributes
    ----------
    T_rotor : float
        Rotor (cage) temperature [degC].
    """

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


class IMDrivePlant(ThreePhaseDrivePlant):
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

    who = "im_plant"
    machine = "induction"
    params_type = InductionMachineParams
    Measurement = IMMeasurement

    def __init__(self, spec: MachineSpec, dt: float, seed: int = 0, substeps: int | None = None,
                 omega0: float = 0.0, thermal: bool = True, deep_bar: bool = True,
                 ambient: float = 20.0, thermal_period: float = 0.1,
                 thermal_params: ThermalParams | None = None, ladder: LadderParams | None = None,
                 rotor_params: DeepBarRotorParams | None = None, overmodulation: bool = True):
        super().__init__(spec, dt, seed, substeps, overmodulation)
        P = self.params
        if self.substeps is None:
            self.substeps = int(default_substeps(P, self.dt))
        omega0 = self._finite(omega0, "omega0")
        ambient = self._finite(ambient, "ambient")
        thermal_period = self._finite(thermal_period, "thermal_period")
        if not thermal_period > 0:
            raise ParameterError(f"im_plant: thermal_period must be > 0 s, got {thermal_period!r}")
        if thermal_params is None:
            thermal_params = ThermalParams()
        elif not isinstance(thermal_params, ThermalParams):
            raise ParameterError(f"im_plant: thermal_params must be ThermalParams, got "
                                 f"{type(thermal_params).__name__}")
        # the resistances of the machine file are given at its T_ref
        thermal_params = thermal_params.replace(T_ref=P.T_ref, T_ambient=ambient)

        self.use_thermal = bool(thermal)
        self.use_deep_bar = bool(deep_bar)
        self.ambient = ambient
        self.motor = InductionMotor(P, omega_m=omega0)
        self.thermal = ThermalNetwork(thermal_params, P.Rs, P.Rr)
        self.deep_bar = DeepBarRotor(P.Rr, P.Llr, ladder, rotor_params,
                                     alpha=thermal_params.alpha_r, T_ref=P.T_ref)
        self.thermal_steps = max(1, round(thermal_period / self.dt))
        self.thermal_period = self.thermal_steps * self.dt
        self._p = float(P.p)
        self._Lm = P.Lm
        #: the compiled period's parameter vectors (drive_plant.im_kernels.PLANT_FIELDS,
        #: THERMAL_FIELDS, DEEP_BAR_FIELDS and the ladder arrays)
        self.qp = np.array([self.dt, float(self.substeps), self.inverter.V_dc,
                            1.0 if self.inverter.overmodulation else 0.0, self.inverter.v_max,
                            self.inverter.dv_error, P.Lm, P.Lls, self._p, P.Rs, P.Rr, P.Llr,
                            self.load.T_max, self.load.tau, float(self.thermal_steps),
                            1.0 if self.use_thermal else 0.0, 1.0 if self.use_deep_bar else 0.0,
                            ambient, _PSI_MIN])
        self.tq = self.thermal.tq
        self.dbp = self.deep_bar.dbp
        self._f_slip = 0.0
        self._w_slip = 0.0
        self._reset_thermal_sums()
        # the first parameters: the DC values at the temperature, then the slip (0 Hz held)
        self._Rr = resistance(P.Rr, thermal_params.alpha_r, self.thermal.theta_r, thermal_params.T_ref)
        self._Llr = P.Llr
        self._Rs = P.Rs
        x = self.kernel_state()
        imk.im_update_parameters(x, self.qp, self.tq, self.dbp, self.deep_bar._R_arr,
                                 self.deep_bar._L_arr)
        za, zb, zc = self._normals()
        a = self.adcs[0]
        imk.im_sample(x, za, zb, zc, self.qp, a.pa, self.encoder.hist, self.encoder.ring,
                      self.encoder.pe)
        self.set_kernel_state(x)

    # ------------------------------------------------------- compiled state
    def kernel_state(self) -> np.ndarray:
        """The plant's state as the flat vector of the compiled period
        (:data:`drive_plant.im_kernels.PLANT_STATE`)."""
        m, ld, th = self.motor, self.load, self.thermal
        return np.array([m.psi_sa, m.psi_sb, m.psi_ra, m.psi_rb, m.omega_m, m.theta_m,
                         float(m.n_events), ld.T_L, ld.T_cmd, th.theta_s, th.theta_r,
                         self._Rs, self._Rr, self._Llr, self._w_slip, self._f_slip,
                         float(self._n_acc), self._acc_is, self._acc_ir, self._acc_Fs, self._acc_Fr,
                         self._acc_w, *self._v_abc, 1.0 if self._blocked else 0.0,
                         *getattr(self, "_i_meas", (0.0, 0.0, 0.0)),
                         getattr(self, "_theta_meas", 0.0), getattr(self, "_omega_meas", 0.0),
                         float(self._k)])

    def set_kernel_state(self, x: np.ndarray) -> None:
        """Take the state back from the flat vector (:meth:`kernel_state`)."""
        v = x.tolist()
        m, ld, th = self.motor, self.load, self.thermal
        (m.psi_sa, m.psi_sb, m.psi_ra, m.psi_rb, m.omega_m, m.theta_m) = v[0:6]
        m.n_events = int(v[6])
        ld.T_L, ld.T_cmd = v[7], v[8]
        th.theta_s, th.theta_r = v[9], v[10]
        self.T_stator, self.T_rotor = v[9], v[10]
        self._Rs, self._Rr, self._Llr, self._w_slip, self._f_slip = v[11:16]
        self._Llr_state = self._Llr
        m.Llr = self._Llr
        self._n_acc = int(v[16])
        self._acc_is, self._acc_ir, self._acc_Fs, self._acc_Fr, self._acc_w = v[17:22]
        self._v_abc = (v[22], v[23], v[24])
        self._blocked = v[25] != 0.0
        self._i_meas = (v[26], v[27], v[28])
        self._theta_meas, self._omega_meas = v[29], v[30]
        self._k = int(v[31])
        self.t_ns = self._k * self.dt_ns

    def _normals(self) -> tuple[float, float, float]:
        """The next standard normal of each phase ADC, in the order a, b, c (0 without noise)."""
        return tuple(adc._normal() if adc.noise else 0.0 for adc in self.adcs)

    def normals(self, m: int) -> np.ndarray:
        """The ADCs' standard normals of the next ``m`` samples, ``(m, 3)`` (columns a, b, c),
        as ``m`` periods of :meth:`step` draw them from the shared generator: each ADC takes
        its blocks (``_NOISE_BLOCK`` normals) in the order a, b, c when its block is used up
        (the three always sample together); zeros, nothing drawn, without noise."""
        out = np.zeros((m, 3))
        adcs = self.adcs
        if not adcs[0].noise:
            return out
        filled = 0
        while filled < m:
            if adcs[0]._pos >= len(adcs[0]._block):
                for adc in adcs:
                    adc._block = adc.rng.standard_normal(_NOISE_BLOCK)
                    adc._pos = 0
            pos = adcs[0]._pos
            take = min(m - filled, len(adcs[0]._block) - pos)
            for j, adc in enumerate(adcs):
                out[filled:filled + take, j] = adc._block[pos:pos + take]
                adc._pos = pos + take
            filled += take
        return out

    def noise_state(self):
        """What :meth:`normals` consumes (generator state, each ADC's block and position)."""
        return (self.rng.bit_generator.state, tuple((a._block, a._pos) for a in self.adcs))

    def set_noise_state(self, st) -> None:
        """Restore :meth:`noise_state`."""
        self.rng.bit_generator.state = st[0]
        for a, (blk, pos) in zip(self.adcs, st[1]):
            a._block, a._pos = blk, pos

    # ------------------------------------------------------------- thermal
    def _reset_thermal_sums(self) -> None:
        self._n_acc = 0
        self._acc_is = 0.0
        self._acc_ir = 0.0
        self._acc_Fs = 0.0
        self._acc_Fr = 0.0
        self._acc_w = 0.0

    @staticmethod
    def _equivalent_frequency(kH: float, kF: float, P: float) -> float:
        """``omega >= 0`` with ``kH omega + kF omega^2 = P`` (loss-averaging frequency)."""
        return imk.equivalent_frequency(float(kH), float(kF), float(P))

    # ---------------------------------------------------------------- outputs
    def temperatures(self) -> tuple[float, float]:
        """``(T_stator, T_rotor)`` [degC] (true, reported with the samples)."""
        return self.T_stator, self.T_rotor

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
    def period(self, x: np.ndarray, v_abc, T_load: float, enable: bool, z) -> None:
        """The compiled period (:func:`drive_plant.im_kernels.im_plant_period`) on the flat
        state ``x`` with finite inputs and the ADC normals ``z = (za, zb, zc)``."""
        e = self.encoder
        imk.im_plant_period(x, float(v_abc[0]), float(v_abc[1]), float(v_abc[2]), float(T_load),
                            bool(enable), z[0], z[1], z[2], self.qp, self.motor._mp, self.tq,
                            self.dbp, self.deep_bar._R_arr, self.deep_bar._L_arr,
                            self.adcs[0].pa, e.hist, e.ring, e.pe)

    def step(self, v_abc_ref, T_load_cmd: float, enable: bool = True) -> str | None:
        """Advance ``t_k -> t_{k+1}`` (module docstring, steps 1-7; compiled:
        :func:`drive_plant.im_kernels.im_plant_period`).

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
            If ``v_abc_ref`` is not three numbers or ``T_load_cmd`` not a number, or the
            state has become non-finite (the sensors cannot convert it).
        """
        v, T, enable, message = self._command(v_abc_ref, T_load_cmd, enable)
        if not enable:
            v = (0.0, 0.0, 0.0)
        x = self.kernel_state()
        self.period(x, v, T, enable, self._normals())
        if not all(math.isfinite(c) for c in x[26:30]):
            raise InputError(f"im_plant.step: the state became non-finite at t = {self.t_ns} ns "
                             f"(sensors cannot convert {x[26:30].tolist()!r})")
        self.set_kernel_state(x)
        return message
