"""The composed PMSM drive plant of seed 003: inverter + PMSM (+ thermal) + DC load machine + sensors.

One call of :meth:`PMSMDrivePlant.step` is one control period ``t_k -> t_{k+1}`` (architecture,
"lockstep" step 5), the same shape as :class:`drive_plant.im_plant.IMDrivePlant`. Within it:

1. **Inverter** (:class:`~drive_plant.three_phase_plant.ThreePhaseInverter`, average model over the
   period, two-level VSI on ``V_dc``): the zero sequence of ``(va*, vb*, vc*)`` is removed,
   the space vector is limited at constant angle to ``|v_s| <= V_dc/sqrt(3)``, and the
   optional per-leg dead-time / device-drop error follows the signs of the phase currents
   at ``t_k``. The average vector is held **in the stationary frame** over the period
   (:meth:`~drive_plant.pmsm.PMSMMotor.step` with ``frame="ab"``), so it turns backwards in
   the rotor frame by ``omega_e dt`` over the period, as the real average voltage does.
2. **Load machine** (:class:`~drive_plant.load_machine.LoadMachine`, the paper's
   torque-controlled DC machine on the shaft): first-order lag on the limited command. The
   motor integrator takes a torque held over the period, so it is given the exact period
   mean of the exponential segment, ``T_inf + (T_L0 - T_inf) tau/dt (1 - e^{-dt/tau})``
   (the load machine's own state is advanced exactly). Its inertia is in the machine's ``J``;
   an extra flywheel the load side couples by a schedule (``J_extra_profile``, seed 001
   Fig. 9-24) sets the inertia of the period, ``J + J_extra(t_k)``, before the motor is
   integrated (:class:`~drive_plant.load_machine.FlywheelCoupling`, as in the DC plant).
3. **Motor** (:class:`~drive_plant.pmsm.PMSMMotor`): dq model with the 6th/12th flux
   harmonics, cogging, the two-node thermal model (magnet flux falls with the magnet
   temperature) and optional magnetic saturation (``extras.saturation``), RK4 substeps (default: :func:`~drive_plant.pmsm.default_substeps` at the
   speed of ``t_k``, recomputed every period).
4. **Gate blocking** (``enable=False`` or a refused command). With all six devices off a
   phase current can only flow through the freewheel diodes *against* the DC link. For a
   PMSM whose line back-EMF stays below ``V_dc`` (here ``sqrt(3) p omega_m Psi_q < V_dc``,
   i.e. ``|omega_m| < V_dc / (sqrt(3) p psi_pm)`` = 452 rad/s for grcar_pmac, 1.44 x the
   rated speed) the diodes never conduct in steady state, so **blocked gates mean zero
   current and zero electromagnetic torque**; what was flowing is quenched into the link in
   ``L |i| / V_dc`` (about 0.1 ms at rated current, one period), which the model does at
   once. Over the period the stator is held open: the period is split into substeps; in
   each, the terminal voltage is set to the back-EMF at the substep's start (``u_dq =
   e_dq``, which keeps ``di/dt = 0`` at ``i = 0``) and the currents are projected back to
   exactly 0 after it. The shaft then coasts under cogging, friction, iron-loss drag and the
   load machine. The reported ``v_abc`` is the mean open-circuit EMF over the period.
   Limitation: above that speed the diode bridge would brake the machine (uncontrolled
   rectification); that is not modelled (the stator stays open).
5. **Sensors**, sampled at ``t_{k+1}`` (:mod:`drive_plant.sensors`): three current ADCs (noise
   from the plant's own ``numpy.random.default_rng(seed)``, channels drawn in the order a, b,
   c) and the incremental encoder (quantised unwrapped angle, windowed speed). The encoder's
   zero is aligned with the magnet's d axis on phase a (``theta_e = p theta_m``). The stator
   and magnet temperatures are reported true (no sensor model); the magnet temperature is
   the rotor temperature of the contract.

As in the other plants, the samples at ``t_k`` are taken once when the plant reaches ``t_k``,
so :meth:`PMSMDrivePlant.measure` may be called any number of times.

Phase quantities: amplitude-invariant Clarke transform (:func:`drive_core.transforms.clarke`).
The inverter, load machine and sensors are built, and the command checked, by
:class:`~drive_plant.three_phase_plant.ThreePhaseDrivePlant`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import ParameterError
from drive_core.machines import MachineSpec, PMSMParams
from drive_core.pmsm_params import PMSMExtras
from drive_core.transforms import inverse_clarke

from .load_machine import FlywheelCoupling
from .pmsm import PMSMMotor, default_substeps, inv_park
from .three_phase_plant import ThreePhaseDrivePlant, ThreePhaseMeasurement

__all__ = ["PMSMDrivePlant", "PMSMMeasurement", "PMSMTruth"]


@dataclass(frozen=True)
class PMSMMeasurement(ThreePhaseMeasurement):
    """What the drive's sensors report at ``t_ns``
    (:class:`~drive_plant.three_phase_plant.ThreePhaseMeasurement`: ``t_ns, i_abc, v_abc,
    theta_m, omega_m, T_stator``; here the stator is winding + iron) and the magnet
    temperature.

    Attributes
    ----------
    T_magnet : float
        Magnet (rotor) temperature [degC].
    """

    T_magnet: float


@dataclass(frozen=True)
class PMSMTruth:
    """The plant's true state at ``t_ns`` (tests, metrics, plots; not for control).

    Attributes
    ----------
    t_ns : int
    i_abc : (float, float, float)
        True phase currents [A].
    i_dq : (float, float)
        True rotor-frame currents [A].
    omega_m, theta_m, theta_e : float
        Speed [rad/s], mechanical and electrical angle [rad] (unwrapped).
    T_e, T_cog, T_L : float
        Electromagnetic, cogging and load-machine torque [N m].
    v_abc : (float, float, float)
        Applied average phase voltages over the previous period [V].
    blocked : bool
        The gates were blocked in the previous period.
    T_stator, T_magnet : float
        Temperatures [degC].
    flux_ratio : float
        Magnet remanence ratio ``s = 1 + alpha_pm (T_magnet - T_ref)`` [-].
    R : float
        Winding resistance at the stator temperature [ohm].
    J : float
        Inertia on the shaft over the next period [kg m^2] (the machine's ``J`` plus a
        coupled flywheel, :class:`~drive_plant.load_machine.FlywheelCoupling`).
    """

    t_ns: int
    i_abc: tuple
    i_dq: tuple
    omega_m: float
    theta_m: float
    theta_e: float
    T_e: float
    T_cog: float
    T_L: float
    v_abc: tuple
    blocked: bool
    T_stator: float
    T_magnet: float
    flux_ratio: float
    R: float
    J: float | None = None


class PMSMDrivePlant(ThreePhaseDrivePlant):
    """Composed PMSM drive plant (truth model) stepping one control period at a time.

    Parameters
    ----------
    spec : MachineSpec
        A ``machine: pmsm`` description (parameters, converter, sensors, load).
    dt : float
        Control period [s], > 0; used as ``dt_ns = round(dt * 1e9)`` ns.
    seed : int
        Seed of the plant's ``numpy.random.default_rng`` (current-sensor noise).
    substeps : int, optional
        RK4 substeps per period; default :func:`~drive_plant.pmsm.default_substeps` at the
        speed of each period's start.
    omega0 : float
        Initial speed [rad/s] (currents, angle and load torque start at 0).
    extras : PMSMExtras, optional
        Flux harmonics, cogging, thermal data, saturation (default ``PMSMExtras()``:
        sinusoidal flux, no cogging, the default thermal model, no saturation). The rig's Grčar values are
        :func:`drive_core.pmsm_params.grcar_pmac_extras`. Temperatures start at ``T_amb``.
    J_extra_profile : str or mapping, optional
        Extra flywheel inertia [kg m^2] the load-machine side couples by this profile
        (:class:`~drive_plant.load_machine.FlywheelCoupling`; seed 001 Fig. 9-24); the
        inertia of period ``t_k -> t_{k+1}`` is ``J + J_extra(t_k)``. None or "": none.
    J_extra_coupling : str
        What the speed does at a coupling instant: ``"speed"`` (continuous, synchronised
        flywheel) or ``"momentum"`` (flywheel at rest, angular momentum conserved).

    Raises
    ------
    ParameterError
        For a non-PMSM spec or bad numbers.
    """

    who = "pmsm_plant"
    machine = "pmsm"
    params_type = PMSMParams
    Measurement = PMSMMeasurement

    def __init__(self, spec: MachineSpec, dt: float, seed: int = 0, substeps: int | None = None,
                 omega0: float = 0.0, extras: PMSMExtras | None = None, J_extra_profile=None,
                 J_extra_coupling: str = "speed"):
        super().__init__(spec, dt, seed, substeps, overmodulation=False)
        omega0 = self._finite(omega0, "omega0")
        extras = PMSMExtras() if extras is None else extras
        if not isinstance(extras, PMSMExtras):
            raise ParameterError(f"pmsm_plant: extras must be PMSMExtras, got {type(extras).__name__}")
        self.extras = extras
        self.motor = PMSMMotor(self.params, extras, omega_m=omega0)
        self.flywheel = (FlywheelCoupling(self.params.J, J_extra_profile, J_extra_coupling)
                         if J_extra_profile not in (None, "") else None)
        self._sample()

    # ---------------------------------------------------------------- outputs
    def _sample(self) -> None:
        """Take the sensor samples at the current ``t_ns`` (once per period)."""
        ia, ib, ic = self.motor.phase_currents()
        a, b, c = self.adcs
        self._i_meas = (a.sample(ia), b.sample(ib), c.sample(ic))
        self._theta_meas, self._omega_meas = self.encoder.sample(self.motor.theta_m)

    def temperatures(self) -> tuple[float, float]:
        """``(T_stator, T_magnet)`` [degC] (true, reported with the samples)."""
        return self.motor.T_s, self.motor.T_r

    def truth(self) -> PMSMTruth:
        """The true state at ``t_ns``."""
        m = self.motor
        return PMSMTruth(self.t_ns, m.phase_currents(), (m.i_d, m.i_q), m.omega_m, m.theta_m,
                         m.theta_e, m.electromagnetic_torque(), m.cogging_torque(), self.load.T_L,
                         self._v_abc, self._blocked, m.T_s, m.T_r, m.remanence_ratio(),
                         m.winding_resistance(),
                         self.flywheel.inertia_at(self.t_ns * 1e-9) if self.flywheel is not None else m.J)

    # ------------------------------------------------------------------- step
    def _n_substeps(self) -> int:
        if self.substeps is not None:
            return self.substeps
        m = self.motor
        return default_substeps(self.params, self.extras, self.dt, m.omega_m, m.omega_eps,
                                i_abs=math.hypot(m.i_d, m.i_q))

    def _open_stator(self, T_L: float) -> tuple[float, float]:
        """Advance one period with the stator open (``i = 0``); the mean EMF ``(v_alpha, v_beta)``."""
        m = self.motor
        m.i_d = m.i_q = 0.0
        n = self._n_substeps()
        h = self.dt / n
        Ld, Lq = self.params.Ld, self.params.Lq
        sa = sb = 0.0
        for _ in range(n):
            # u_dq = e_dq keeps di/dt = 0 at i = 0 (derivatives at u = 0 are -e/L)
            did, diq = m.derivatives(m.state, 0.0, 0.0, T_L)[:2]
            ud, uq = -Ld * did, -Lq * diq
            th0 = m.theta_e
            m.step(h, ud, uq, T_L, frame="dq", substeps=1)
            a, b = inv_park(0.5 * (th0 + m.theta_e), ud, uq)
            sa += a
            sb += b
            m.i_d = m.i_q = 0.0
        return sa / n, sb / n

    def step(self, v_abc_ref, T_load_cmd: float, enable: bool = True) -> str | None:
        """Advance ``t_k -> t_{k+1}``.

        Parameters
        ----------
        v_abc_ref : (float, float, float)
            Phase-to-neutral voltage references ``va*, vb*, vc*`` [V] for this period.
        T_load_cmd : float
            Load-machine torque command [N m] (positive opposes positive rotation).
        enable : bool
            Inverter gates enabled; False blocks them (zero current, zero torque: module
            docstring, item 4).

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
        v, T, enable, message = self._command(v_abc_ref, T_load_cmd, enable)
        load = self.load
        dt = self.dt
        T_inf = load.limit(T)
        T_L0 = load.T_L
        # exact period mean of the load machine's exponential segment
        x = dt / load.tau
        T_mean = T_inf + (T_L0 - T_inf) * (-math.expm1(-x) / x)
        m = self.motor
        if self.flywheel is not None:
            self.flywheel.apply(m, self.t_ns * 1e-9)
        if enable:
            if self.inverter.dv_error:
                i_abc = m.phase_currents()
            else:
                i_abc = (0.0, 0.0, 0.0)
            va, vb = self.inverter.applied_vector(v, i_abc)
            m.step(dt, va, vb, T_mean, frame="ab", substeps=self._n_substeps())
        else:
            va, vb = self._open_stator(T_mean)
        self._v_abc = inverse_clarke(va, vb)
        load.advance(T_inf, dt)
        self._blocked = not enable
        self._k += 1
        self.t_ns = self._k * self.dt_ns
        self._sample()
        return message

