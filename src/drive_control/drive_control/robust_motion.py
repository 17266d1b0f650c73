"""Robust motion control by estimated mechanical quantities (seed 001 §9.4), DC or PMSM.

Two controllers that act on torque (current) and speed only, through the nominal
mechanics :math:`J_n\\dot\\omega = K_{tn} i - T_{dis}` (:class:`MotionModel`: ``J_n``,
``K_tn``, ``B_n`` of a DC machine, ``K_t``, or of a PMSM, :math:`k_t = 3/2\\,p\\,\\psi_{pm}` with
``i`` = :math:`i_q`). Each has a machine-agnostic core,
``current_reference(omega_ref, y, i_meas, i_max) -> i_ref`` (the torque-current reference of
the period from the speed feedback ``y`` and the measured torque current), and, on a DC
machine, the DC controllers' interface (``step_values(omega_ref, y, i_a, i_max, V_dc) ->
ControlOutput``, ``reset()``, ``describe()``; see :mod:`drive_control.dc_cascade`) ending in
the rig's IMC current PI with back-EMF feed-forward
(:meth:`drive_control.dc_cascade.CascadeGains.design`, current part). On the PMSM the inner
loop is the FOC's current control in torque mode (``i_q^* = i_ref``,
:class:`drive_control.pmsm_foc.PMSMFOCController`; the stage
:mod:`drive_control.robust_motion_stage` composes them).

Robust acceleration controller (:class:`RobustAccelerationController`)
----------------------------------------------------------------------
Seed 001, Figs. 9-17 and 9-19 to 9-21. The outer *acceleration reference generator*
(Fig. 9-17) is a speed controller producing an acceleration reference

.. math::  \\dot\\omega^{ref} = K_v(\\omega^{ref} - \\omega) + K_{iv}\\int(\\omega^{ref} - \\omega)dt

and the *robust motion controller* turns it into the torque-current reference with the
auxiliary gain :math:`J_n/K_{tn}` and the direct feedback of the estimated disturbance
torque (Fig. 9-20):

.. math::  I_a^{ref} = \\frac{J_n}{K_{tn}}\\dot\\omega^{ref} + \\frac{\\hat T_{dis}}{K_{tn}},

with :math:`\\hat T_{dis}` from the disturbance observer of eq. (9.40)
(:class:`drive_estimators.disturbance_observer.DisturbanceObserver`, cut-off ``g``, fed
with the limited current reference as in Fig. 9-19, or the measured current). Its speed
(``speed_source``) is the encoder's measured speed, or the instantaneous speed observer's
(eqs. (9.41)-(9.47), fed the encoder angle read every ``K`` periods): the DOB on the
observer's speed (seed 001 §9.4.2: the observer "is an expansion of the disturbance
observer"), for a low-resolution encoder whose counted speed would put
:math:`g J_n \\Delta\\omega_q` of noise on :math:`\\hat T_{dis}`. With
:math:`T_{dis} = K_{tn} I_a - J_n\\dot\\omega` (eq. (9.39)) the loop becomes (Fig. 9-21)

.. math::  J_n\\,s\\,\\omega = J_n\\dot\\omega^{ref} - \\frac{s}{s + g}\\,T_{dis},

i.e. a pure nominal inertia driven by the acceleration reference, and a disturbance
(load, friction, inertia and torque-constant errors) that only acts through the high-pass
:math:`s/(s + g)`: a constant load leaves no steady-state error even with a P speed
controller (infinite static stiffness), and a load step :math:`\\Delta T` gives a speed
dip of the order :math:`\\Delta T/(J_n(g + K_v))` instead of the :math:`\\Delta T/(J K_v)`
droop of the same P loop without the feedback (``dob_feedback=False``), whose stiffness is
only :math:`J K_v`.

Self-tuning speed controller (:class:`SelfTuningSpeedController`)
-----------------------------------------------------------------
Seed 001, Fig. 9-23 (STR based on inertia identification): a PI speed controller whose
gains are re-designed from the identified inertia :math:`\\hat J` every ``T1`` (pole
placement of :meth:`~drive_control.dc_cascade.CascadeGains.design`: critically damped
double pole at :math:`-\\omega_s`, :math:`K_{p\\omega} = (2\\hat J\\omega_s - B_n)/K_{tn}`,
:math:`K_{i\\omega} = \\hat J\\omega_s^2/K_{tn}`), fed by the instantaneous speed observer
(eqs. (9.41)-(9.47)) and the sliding-window inertia identifier (eqs. (9.48)-(9.53)).
"""

from __future__ import annotations

import math
from typing import Any

from drive_core.errors import InputError, ParameterError
from drive_core.machines import DCMachineParams, MachineSpec
from drive_estimators.disturbance_observer import (DisturbanceObserver, MotionModel, check_finite_inputs,
                                                   positive_parameter)

from .dc_cascade import CascadeGains, ControlOutput, _check_common
from .pi import PI

__all__ = ["MotionModel", "RobustAccelerationController", "SelfTuningSpeedController", "make_motion_controller",
           "MOTION_CONTROLLER_KINDS", "SPEED_SOURCES", "speed_pi_design"]

_NAN = math.nan

#: speed feedback of the DOB controller: the encoder's measured speed or the instantaneous speed observer's
SPEED_SOURCES = ("encoder", "observer")


def speed_pi_design(J: float, B: float, K_t: float, omega_s: float) -> tuple[float, float, float]:
    """Pole-placement speed PI ``(Kp_w [A s/rad], Ki_w [A/rad], b_w [-])`` for inertia ``J`` [kg m^2].

    The speed part of :meth:`drive_control.dc_cascade.CascadeGains.design` (same arithmetic)
    for any torque current: a critically damped double pole at :math:`-\\omega_s`,
    :math:`K_{p\\omega} = (2J\\omega_s - B)/K_t`, :math:`K_{i\\omega} = J\\omega_s^2/K_t`, and the
    set-point weight :math:`b_\\omega = K_{i\\omega}/(K_{p\\omega}\\omega_s)` that cancels the PI zero.

    Raises
    ------
    ParameterError
        ``omega_s`` below the machine's own damping ``B/(2J)`` (no positive ``Kp_w``).
    """
    Kp_w = (2.0 * J * omega_s - B) / K_t
    if not Kp_w > 0.0:
        raise ParameterError(f"omega_s: {omega_s:g} rad/s is below the machine's own damping B/(2J) = "
                             f"{B / (2.0 * J):g} rad/s; choose a larger speed bandwidth")
    Ki_w = J * omega_s * omega_s / K_t
    return Kp_w, Ki_w, Ki_w / (Kp_w * omega_s)


def _dc_params(machine) -> DCMachineParams | None:
    """The DC machine's parameters (the IMC current loop needs R, L, Ke), else None."""
    p = machine.parameters if isinstance(machine, MachineSpec) else machine
    return p if isinstance(p, DCMachineParams) else None


def _flag(where: str, name: str, value) -> bool:
    if not isinstance(value, bool):
        raise ParameterError(f"{where} {name}: must be true or false, got {value!r}")
    return value


class _CurrentLoop:
    """The rig's IMC current PI with back-EMF feed-forward (the cascade's inner loop).

    Gains :math:`K_{p,i} = L\\omega_c`, :math:`K_{i,i} = R\\omega_c` from
    :meth:`~drive_control.dc_cascade.CascadeGains.design`; back-calculation anti-windup
    at :math:`\\pm V_{dc}`.
    """

    def __init__(self, machine: DCMachineParams, omega_c: float, dt: float, back_emf_ff: bool = True):
        g = CascadeGains.design(machine, omega_c=omega_c, omega_s=omega_c / 10.0, back_emf_ff=back_emf_ff)
        if omega_c * dt > 1.0:
            raise ParameterError(f"omega_c: current bandwidth {omega_c:g} rad/s too high for dt = "
                                 f"{dt:g} s (need omega_c*dt <= 1)")
        self.gains = g
        self.pi = PI(g.Kp_i, g.Ki_i, name="current PI")
        self.Ke_ff = machine.Ke if back_emf_ff else 0.0
        self.dt = dt

    def reset(self) -> None:
        self.pi.reset()

    def step(self, i_ref: float, i_a: float, omega_m: float, V_dc: float) -> float:
        e = i_ref - i_a
        ff = self.Ke_ff * omega_m
        u = self.pi.compute_output(e, -V_dc - ff, V_dc - ff)
        self.pi.update(self.dt, e, u)
        return u + ff


class _MotionCore:
    """What both motion controllers share on a DC machine: :meth:`step_values`, the
    machine-agnostic ``current_reference`` of the subclass followed by the IMC current loop
    (:class:`_CurrentLoop`, back-EMF feed-forward on the loop's own speed feedback)."""

    where = "motion controller"
    current: _CurrentLoop | None = None

    def _speed_input_name(self) -> str:
        """How ``y`` is named in an error: the speed ``omega_m`` or the encoder angle ``theta_m``."""
        return "theta_m"

    def current_reference(self, omega_ref: float, y: float, i_meas: float, i_max: float) -> float:
        raise NotImplementedError

    def feedback_speed(self) -> float:
        raise NotImplementedError

    def step_values(self, omega_ref: float, y: float, i_a: float, i_max: float, V_dc: float) -> ControlOutput:
        """One control period on the DC machine (``current_reference`` + the current loop).

        Parameters
        ----------
        omega_ref : float
            Speed reference [rad/s].
        y : float
            The speed input of ``current_reference``: the measured speed ``omega_m`` [rad/s],
            or the encoder angle ``theta_m`` [rad] where an observer reads it.
        i_a : float
            Measured armature current [A].
        i_max : float
            Current limit [A], >= 0.
        V_dc : float
            DC link [V], > 0.

        Returns
        -------
        ControlOutput
            ``v_ref`` [V] in +-V_dc, ``i_ref`` [A] in +-i_max.

        Raises
        ------
        InputError
            A non-finite input, ``i_max < 0`` or ``V_dc <= 0`` (named).
        ParameterError
            The controller has no DC machine (no current loop of its own).
        """
        check_finite_inputs(self.where, **{self._speed_input_name(): y})
        _check_common(omega_ref, 0.0, i_a, i_max, V_dc)
        if self.current is None:
            raise ParameterError(f"{self.where}: step_values needs a DC machine's current loop; "
                                 "use current_reference with the machine's own current control")
        i_ref = self.current_reference(omega_ref, y, i_a, i_max)
        v_ref = self.current.step(i_ref, i_a, self.feedback_speed(), V_dc)
        return ControlOutput(v_ref=v_ref, i_ref=i_ref)


class RobustAccelerationController(_MotionCore):
    """Acceleration control with disturbance-torque feedback (seed 001, Figs. 9-19 to 9-21).

    Parameters
    ----------
    machine : DCMachineParams, PMSMParams, MachineSpec or MotionModel
        Nominal model: :math:`J_n` [kg m^2], :math:`K_{tn}` [N m/A] (:class:`MotionModel`);
        a DC machine's ``R`` [ohm], ``L`` [H], ``Ke`` [V s/rad] also give the current loop and
        feed-forward of :meth:`step_values` (otherwise the inner loop is the caller's, e.g. the
        PMSM's FOC, fed with :meth:`current_reference`).
    dt : float
        Control period [s].
    K_v : float
        Speed-controller gain of the acceleration reference generator [1/s] (the nominal
        speed bandwidth), default 2 pi 30.
    K_iv : float
        Integral gain of the speed controller [1/s^2], default 0 (a P speed controller:
        with the DOB the loop needs no integrator).
    g : float
        Cut-off of the disturbance observer's low-pass filter [rad/s], default 2 pi 200
        (limited by the encoder speed window's 0.5 ms lag and the current loop in the DOB loop).
    omega_c : float
        Current-loop bandwidth [rad/s], default 2 pi 300 (as the cascade).
    dob_feedback : bool
        Feed the estimated disturbance back (Fig. 9-20); False runs the same loop without
        it (the observer still runs, its estimate is reported).
    dob_current : str
        ``"reference"``: the observer takes the (limited) current reference, as Fig. 9-19;
        ``"measured"``: the measured armature current.
    back_emf_ff : bool
        Back-EMF feed-forward in the current loop (default on).
    speed_source : str
        ``"encoder"``: the speed input ``y`` is the measured speed [rad/s]; ``"observer"``:
        ``y`` is the encoder angle [rad], read every ``K`` periods by the instantaneous speed
        observer (eqs. (9.41)-(9.47), its torque current the reference of the period before,
        as (9.35)), whose speed feeds the DOB and the speed controller.
    K : int
        Observer: control periods per encoder read-out (``T1 = K dt``).
    pole : float
        Observer: double error pole per read-out, [0, 1).
    angle_resolution : float
        Observer: encoder count [rad] (``2 pi / cpr``).
    """

    kind = "dob"
    where = "robust acceleration controller"

    def _speed_input_name(self) -> str:
        return "omega_m" if self.speed_observer is None else "theta_m"

    def __init__(self, machine, dt: float, K_v: float = 2.0 * math.pi * 30.0, K_iv: float = 0.0,
                 g: float = 2.0 * math.pi * 200.0, omega_c: float = 2.0 * math.pi * 300.0,
                 dob_feedback: bool = True, dob_current: str = "reference", back_emf_ff: bool = True,
                 speed_source: str = "encoder", K: int = 10, pole: float = 0.6, angle_resolution: float = 0.0):
        m = MotionModel.of(machine)
        where = "robust acceleration controller"
        self.machine = machine.parameters if isinstance(machine, MachineSpec) else machine
        self.model = m
        self.dt = positive_parameter(where, "dt", dt)
        self.K_v = positive_parameter(where, "K_v", K_v)
        if isinstance(K_iv, bool) or not isinstance(K_iv, (int, float)) or not (0.0 <= K_iv < math.inf):
            raise ParameterError(f"{where} K_iv: must be a finite number >= 0, got {K_iv!r}")
        self.K_iv = float(K_iv)
        _flag(where, "dob_feedback", dob_feedback)
        if dob_current not in ("reference", "measured"):
            raise ParameterError(f"{where} dob_current: 'reference' or 'measured', got {dob_current!r}")
        self.dob_feedback = dob_feedback
        self.dob_current = dob_current
        if speed_source not in SPEED_SOURCES:
            raise ParameterError(f"{where} speed_source: one of {', '.join(SPEED_SOURCES)}, got {speed_source!r}")
        self.speed_source = speed_source
        self.speed_observer = None
        if speed_source == "observer":
            from drive_estimators.instantaneous_speed_observer import InstantaneousSpeedObserver

            self.speed_observer = InstantaneousSpeedObserver(m.J_n, m.K_tn, self.dt, K, pole, angle_resolution,
                                                             B_n=m.B_n)
        self.dob = DisturbanceObserver(m.J_n, m.K_tn, g, self.dt)
        self.omega_c = positive_parameter(where, "omega_c", omega_c)
        dc = _dc_params(machine)
        self.current = (_CurrentLoop(dc, self.omega_c, self.dt, _flag(where, "back_emf_ff", back_emf_ff))
                        if dc is not None else None)
        self._J_over_K = m.J_n / m.K_tn
        self._inv_K = 1.0 / m.K_tn
        self.reset()

    def reset(self) -> None:
        """Clear the observers, the speed integrator and the current PI."""
        self.dob.reset()
        if self.current is not None:
            self.current.reset()
        if self.speed_observer is not None:
            self.speed_observer.reset()
        self.speed_integral = 0.0   # K_iv * integral of the speed error [rad/s^2]
        self.T_dis = 0.0            # last disturbance estimate [N m]
        self.accel_ref = 0.0        # last acceleration reference [rad/s^2]
        self.omega_fb = 0.0         # last speed feedback [rad/s]
        self._i_prev = None         # the current reference held over the period just ended [A]

    def current_reference(self, omega_ref: float, y: float, i_meas: float, i_max: float) -> float:
        """The torque-current reference of the period (Fig. 9-20), machine-agnostic.

        Parameters
        ----------
        omega_ref : float
            Speed reference [rad/s].
        y : float
            Measured speed [rad/s] (``speed_source`` encoder) or encoder angle [rad] (observer).
        i_meas : float
            Measured torque current [A] (DC armature current, PMSM :math:`i_q`).
        i_max : float
            Current limit [A], >= 0.

        Returns
        -------
        float
            :math:`I^{ref} = (J_n/K_{tn})\\dot\\omega^{ref} + \\hat T_{dis}/K_{tn}` limited to
            ``+-i_max`` [A]; the DOB is advanced with it (or with ``i_meas``).

        Raises
        ------
        InputError
            A non-finite input or ``i_max < 0`` (named).
        """
        check_finite_inputs("robust acceleration controller", omega_ref=omega_ref, y=y, i_meas=i_meas,
                            i_max=i_max)
        if i_max < 0.0:
            raise InputError(f"robust acceleration controller input i_max: must be >= 0 [A], got {i_max!r}")
        if self.speed_observer is not None:
            omega_m = self.speed_observer.step(self._i_prev if self._i_prev is not None else i_meas, y)
        else:
            omega_m = y
        self.omega_fb = omega_m
        T_dis = self.dob.estimate(omega_m)
        self.T_dis = T_dis
        e = omega_ref - omega_m
        a_ref = self.K_v * e + self.speed_integral
        self.accel_ref = a_ref
        i_ref = self._J_over_K * a_ref
        if self.dob_feedback:
            i_ref += self._inv_K * T_dis
        sat = i_ref > i_max or i_ref < -i_max
        i_ref = i_max if i_ref > i_max else (-i_max if i_ref < -i_max else i_ref)
        # conditional integration: no speed-integral wind-up while the current is limited
        if self.K_iv and not (sat and (e * i_ref) > 0.0):
            self.speed_integral += self.K_iv * self.dt * e
        self.dob.update(i_ref if self.dob_current == "reference" else i_meas)
        self._i_prev = i_ref
        return i_ref

    def feedback_speed(self) -> float:
        """The speed [rad/s] of the period the loop runs on (encoder or observer)."""
        return self.omega_fb

    def describe(self) -> dict[str, Any]:
        """Settings for the experiment description."""
        d = {"kind": self.kind, "dt": self.dt, "K_v": self.K_v, "K_iv": self.K_iv, "g": self.dob.g,
             "omega_c": self.omega_c, "dob_feedback": self.dob_feedback,
             "dob_current": self.dob_current, "J_n": self.model.J_n, "K_tn": self.model.K_tn,
             "speed_source": self.speed_source}
        if self.current is not None:
            d.update(Kp_i=self.current.gains.Kp_i, Ki_i=self.current.gains.Ki_i)
        o = self.speed_observer
        if o is not None:
            d.update(T1=o.T1, K=o.K, pole=o.pole, gamma1=o.gamma1, gamma2=o.gamma2)
        return d


class SelfTuningSpeedController(_MotionCore):
    """STR speed control based on inertia identification (seed 001, Fig. 9-23).

    Every control period ``T2 = dt`` the instantaneous speed observer (eqs. (9.41)-(9.47))
    gives the speed from the encoder angle read every ``T1 = K dt``; a two-degree-of-freedom
    PI speed controller on that speed feeds the IMC current loop. At every read-out the
    inertia identifier (eqs. (9.48)-(9.53), least squares in acceleration units by default:
    ``identifier_form``) takes the counted section-mean speeds and the matching mean measured
    current (:meth:`_identify`), and the speed PI is re-designed for :math:`\\hat J`
    (:meth:`~drive_control.dc_cascade.CascadeGains.design` pole placement: double pole at
    :math:`-\\omega_s` whatever the inertia). With ``adapt_observer`` the observer's model
    inertia follows :math:`\\hat J` as well.

    Parameters
    ----------
    machine : DCMachineParams, PMSMParams, MachineSpec or MotionModel
        Nominal model (:class:`MotionModel`; ``J_n`` is the initial :math:`\\hat J`); a DC
        machine also gives the current loop of :meth:`step_values` (otherwise the caller's
        current control is fed with :meth:`current_reference`).
    dt : float
        Control period ``T2`` [s] (Fig. 9-24: 100 us).
    K : int
        Control periods per encoder read-out, ``T1 = K dt`` (Fig. 9-24: 50, 5 ms).
    M : int
        Identification window in read-outs (Fig. 9-24: 50).
    angle_resolution : float
        Encoder count [rad] (``2 pi / cpr``).
    omega_s : float
        Speed-loop bandwidth [rad/s], default 2 pi 10.
    omega_c : float
        Current-loop bandwidth [rad/s], default 2 pi 300 (the PMSM: the FOC's current
        bandwidth; ``omega_s < omega_c / 2`` is required).
    pole : float
        Observer error pole per read-out (Fig. 9-24: 0.6).
    identify : bool
        False keeps the nominal inertia (the fixed-gain comparison); the identifier still runs.
    adapt_observer : bool
        The observer uses :math:`\\hat J` (default True).
    min_excitation : float
        The identifier's least rms acceleration change over its window [rad/s^2] for an
        update (:class:`~drive_estimators.inertia_identifier.InertiaIdentifier`, as its square),
        default 200 (the DC servo's; it scales with ``K_tn i / J_n``).
    J_bounds : tuple of float, optional
        ``(J_min, J_max)`` of the identifier [kg m^2]; default ``(max(J_n/10, 1.25 B_n/(2 omega_s)),
        10 J_n)``: below ``B_n/(2 omega_s)`` the pole placement has no solution (a speed jolt
        the identifier reads as a tiny inertia, e.g. a flywheel clutched in at rest, must
        not stop the controller).
    identifier_form : str
        Which side of (9.50) the identifier's least squares puts the error on
        (:data:`~drive_estimators.inertia_identifier.IDENTIFIER_FORMS`): ``"acceleration"``
        (default: the encoder's quantisation sits in the acceleration change; the PMSM's
        :math:`\\hat J` read 3-7 % low with the seed's form) or ``"torque"`` (the seed's (9.52)).
    """

    kind = "str"
    where = "self-tuning speed controller"

    def __init__(self, machine, dt: float, K: int = 50, M: int = 50, angle_resolution: float = 0.0,
                 omega_s: float = 2.0 * math.pi * 10.0, omega_c: float = 2.0 * math.pi * 300.0,
                 pole: float = 0.6, identify: bool = True, adapt_observer: bool = True,
                 J_bounds: tuple[float, float] | None = None, min_excitation: float = 200.0,
                 identifier_form: str = "acceleration"):
        from drive_estimators.inertia_identifier import InertiaIdentifier
        from drive_estimators.instantaneous_speed_observer import InstantaneousSpeedObserver

        m = MotionModel.of(machine)
        where = "self-tuning speed controller"
        self.machine = machine.parameters if isinstance(machine, MachineSpec) else machine
        self.model = m
        self.dt = positive_parameter(where, "dt", dt)
        self.omega_s = positive_parameter(where, "omega_s", omega_s)
        self.identify = _flag(where, "identify", identify)
        self.adapt_observer = _flag(where, "adapt_observer", adapt_observer)
        self.observer = InstantaneousSpeedObserver(m.J_n, m.K_tn, self.dt, K, pole, angle_resolution, B_n=m.B_n)
        # the pole placement needs Kp_w = (2 J omega_s - B)/Kt > 0 (speed_pi_design):
        # below J = B/(2 omega_s) no re-design exists; the identifier's estimate is bounded
        # 25 % above that (Kp_w >= B/(4 Kt), so the set-point weight b_w stays finite)
        J_feasible = 1.25 * m.B_n / (2.0 * self.omega_s)
        lo, hi = J_bounds if J_bounds is not None else (max(m.J_n / 10.0, J_feasible), m.J_n * 10.0)
        if self.identify and lo < J_feasible:
            raise ParameterError(f"{where} J_bounds: J_min = {lo:.4g} kg m^2 is below 1.25 B_n/(2 omega_s) = "
                                 f"{J_feasible:.4g} kg m^2, where no speed PI places the poles at -omega_s")
        self.identifier = InertiaIdentifier(m.K_tn, self.observer.T1, M, J_init=m.J_n, J_min=lo, J_max=hi,
                                            min_excitation=positive_parameter(where, "min_excitation",
                                                                              min_excitation) ** 2,
                                            form=identifier_form)
        self.omega_c = positive_parameter(where, "omega_c", omega_c)
        dc = _dc_params(machine)
        self.current = _CurrentLoop(dc, self.omega_c, self.dt) if dc is not None else None
        if not self.omega_s < 0.5 * self.omega_c:
            raise ParameterError(f"{where} omega_s: {omega_s:g} rad/s must be < omega_c/2")
        self.speed_pi = PI(0.0, 0.0, name="speed PI")
        self.J_used = m.J_n
        self._design(m.J_n)
        self.reset()

    def _design(self, J: float) -> None:
        """Pole-placement speed PI for inertia ``J`` (:func:`speed_pi_design`)."""
        Kp_w, Ki_w, b_w = speed_pi_design(J, self.model.B_n, self.model.K_tn, self.omega_s)
        pi = self.speed_pi
        pi.Kp, pi.Ki, pi.T_t = Kp_w, Ki_w, Kp_w / Ki_w
        self.b_w = b_w
        self.J_used = J

    def reset(self) -> None:
        """Clear the observer, the identifier, both PIs; back to the nominal inertia."""
        self.observer.reset()
        self.observer.set_inertia(self.model.J_n)
        self.identifier.reset()
        if self.current is not None:
            self.current.reset()
        self.speed_pi.reset()
        self._design(self.model.J_n)
        self._n_sum = 0
        self._i_up = self._i_down = 0.0
        self._i_up_prev = None
        self._theta_prev = None
        self._i_meas_prev = None
        self._readouts = 0
        self._i_prev = None
        self.omega_hat = 0.0
        self.omega_count = math.nan

    def _identify(self, theta_m: float) -> None:
        """A read-out: feed the identifier (9.48)-(9.53), re-design the speed PI (Fig. 9-23).

        The speed samples are the counted section means
        :math:`\\bar\\omega[m] = (\\theta[m] - \\theta[m-1])/T_1` (exact up to one count, whatever
        the inertia). The observer's speed is model-based: fed with it (its section mean, or
        its speed at the read-outs) the identifier confirms the observer's own inertia, and
        with the observer adapted to :math:`\\hat J` the estimate ran away to ``J_min`` after
        the PMSM's 3 J_n switch (docs/motion_observers.md, section 4). Their
        increment is :math:`J(\\bar\\omega[m] - \\bar\\omega[m-1]) = \\int \\Lambda(t)(K_t i -
        T_{dis})dt` with :math:`\\Lambda` the triangle over the last two sections (peak 1 at
        :math:`t_{m-1}`), so the current paired with it is the triangle-weighted mean
        :math:`\\tilde i[m]`: rising weights over section ``m-1``, falling over section ``m``.
        The nominal viscous friction :math:`B_n(\\bar\\omega[m] + \\bar\\omega[m-1])/2` is
        passed as the known torque.
        """
        K = self.observer.K
        if self._theta_prev is not None and self._n_sum == K:
            w_prev = self.omega_count
            self.omega_count = (theta_m - self._theta_prev) / self.observer.T1
            if self._i_up_prev is not None:
                i_tri = (self._i_up_prev + self._i_down) / K
                # nominal viscous friction over the same triangle (trapezoid of the two means)
                T_B = self.model.B_n * 0.5 * (self.omega_count + w_prev)
                J = self.identifier.step(self.omega_count, i_tri, T_known=T_B)
                if self.identify and J != self.J_used:
                    self._design(J)
                    if self.adapt_observer:
                        self.observer.set_inertia(J)
            self._i_up_prev = self._i_up
        self._theta_prev = theta_m
        self._i_up = self._i_down = 0.0
        self._n_sum = 0

    @property
    def J_hat(self) -> float:
        """The identified inertia [kg m^2]."""
        return self.identifier.J

    def feedback_speed(self) -> float:
        """The observer's speed [rad/s] of the period (the speed PI's feedback)."""
        return self.omega_hat

    def current_reference(self, omega_ref: float, theta_m: float, i_meas: float, i_max: float) -> float:
        """The torque-current reference of period ``T2`` (Fig. 9-23), machine-agnostic.

        Parameters
        ----------
        omega_ref : float
            Speed reference [rad/s].
        theta_m : float
            Encoder angle [rad] (read by the observer every ``T1``).
        i_meas : float
            Measured torque current [A] (DC armature current, PMSM :math:`i_q`).
        i_max : float
            Current limit [A], >= 0.

        Returns
        -------
        float
            The speed PI's output [A] in ``+-i_max``.

        Raises
        ------
        InputError
            A non-finite input or ``i_max < 0`` (named).
        """
        check_finite_inputs("self-tuning speed controller", omega_ref=omega_ref, theta_m=theta_m,
                            i_meas=i_meas, i_max=i_max)
        if i_max < 0.0:
            raise InputError(f"self-tuning speed controller input i_max: must be >= 0 [A], got {i_max!r}")
        i_a = i_meas
        obs = self.observer
        # torque current of the interval just ended: the reference held over it (9.35)
        i_tq = self._i_prev if self._i_prev is not None else i_a
        w = obs.step(i_tq, theta_m)
        self.omega_hat = w
        if self._theta_prev is None:
            self._theta_prev = theta_m      # the observer's first read-out
        if self._i_meas_prev is not None:
            # measured current over the interval just ended (trapezoid), weighted for the
            # triangular kernel that pairs the counted speeds' increment (see _identify)
            i_int = 0.5 * (self._i_meas_prev + i_a)
            x = (self._n_sum + 0.5) / obs.K
            self._i_up += x * i_int
            self._i_down += (1.0 - x) * i_int
            self._n_sum += 1
        self._i_meas_prev = i_a
        if obs.n_readouts != self._readouts:
            self._readouts = obs.n_readouts
            self._identify(theta_m)
        spi = self.speed_pi
        e = omega_ref - w
        p_in = self.b_w * omega_ref - w
        i_ref = spi.compute_output(e, -i_max, i_max, p_input=p_in)
        spi.update(self.dt, e, i_ref, p_input=p_in)
        self._i_prev = i_ref
        return i_ref

    def describe(self) -> dict[str, Any]:
        """Settings for the experiment description."""
        o = self.observer
        return {"kind": self.kind, "dt": self.dt, "T1": o.T1, "K": o.K, "M": self.identifier.M,
                "pole": o.pole, "gamma1": o.gamma1, "gamma2": o.gamma2, "omega_s": self.omega_s,
                "omega_c": self.omega_c, "identify": self.identify,
                "adapt_observer": self.adapt_observer, "J_n": self.model.J_n, "K_tn": self.model.K_tn,
                "min_excitation": self.identifier.min_excitation ** 0.5, "identifier_form": self.identifier.form}


MOTION_CONTROLLER_KINDS = ("dob", "str")


def make_motion_controller(kind: str, machine, dt: float, **settings):
    """:class:`RobustAccelerationController` (``"dob"``) or :class:`SelfTuningSpeedController` (``"str"``).

    Raises
    ------
    ParameterError
        Unknown ``kind`` or setting (named).
    """
    cls = {"dob": RobustAccelerationController, "str": SelfTuningSpeedController}.get(kind)
    if cls is None:
        raise ParameterError(f"motion controller kind: unknown {kind!r}; known: "
                             f"{', '.join(MOTION_CONTROLLER_KINDS)}")
    import inspect

    known = [p for p in inspect.signature(cls).parameters if p not in ("machine", "dt")]
    bad = sorted(set(settings) - set(known))
    if bad:
        raise ParameterError(f"motion controller {kind!r}: unknown setting(s) {', '.join(bad)}; "
                             f"known: {', '.join(known)}")
    return cls(machine, dt, **settings)
