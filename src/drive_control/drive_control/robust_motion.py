"""Robust motion control of the DC machine by estimated mechanical quantities (seed 001 §9.4).

Two controllers, both with the DC controllers' interface (``step_values(omega_ref,
omega_m, i_a, i_max, V_dc) -> ControlOutput``, ``reset()``, ``describe()``; see
:mod:`drive_control.dc_cascade`), both ending in the rig's IMC current PI with back-EMF
feed-forward (:meth:`drive_control.dc_cascade.CascadeGains.design`, current part).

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
with the limited current reference as in Fig. 9-19, or the measured current). With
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

import dataclasses
import math
from typing import Any

from drive_core.errors import ParameterError
from drive_core.machines import DCMachineParams, MachineSpec
from drive_estimators.disturbance_observer import DisturbanceObserver, check_finite_inputs, positive_parameter

from .dc_cascade import CascadeGains, ControlOutput, _check_common
from .pi import PI

__all__ = ["RobustAccelerationController", "SelfTuningSpeedController", "make_motion_controller",
           "MOTION_CONTROLLER_KINDS"]

_NAN = math.nan


def _params(machine) -> DCMachineParams:
    if isinstance(machine, MachineSpec):
        if machine.machine != "dc" or not isinstance(machine.parameters, DCMachineParams):
            raise ParameterError(f"robust motion control: needs a DC machine, got {machine.machine!r}")
        return machine.parameters
    if not isinstance(machine, DCMachineParams):
        raise ParameterError(f"machine: need DCMachineParams or MachineSpec, got {type(machine).__name__}")
    return machine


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


class RobustAccelerationController:
    """Acceleration control with disturbance-torque feedback (seed 001, Figs. 9-19 to 9-21).

    Parameters
    ----------
    machine : DCMachineParams or MachineSpec
        Nominal model: ``J`` (:math:`J_n`) [kg m^2], ``Kt`` (:math:`K_{tn}`) [N m/A],
        ``R`` [ohm], ``L`` [H], ``Ke`` [V s/rad] (current loop and feed-forward).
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
    """

    kind = "dob"

    def __init__(self, machine, dt: float, K_v: float = 2.0 * math.pi * 30.0, K_iv: float = 0.0,
                 g: float = 2.0 * math.pi * 200.0, omega_c: float = 2.0 * math.pi * 300.0,
                 dob_feedback: bool = True, dob_current: str = "reference", back_emf_ff: bool = True):
        m = _params(machine)
        where = "robust acceleration controller"
        self.machine = m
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
        self.dob = DisturbanceObserver(m.J, m.Kt, g, self.dt)
        self.current = _CurrentLoop(m, positive_parameter(where, "omega_c", omega_c), self.dt,
                                    _flag(where, "back_emf_ff", back_emf_ff))
        self._J_over_K = m.J / m.Kt
        self._inv_K = 1.0 / m.Kt
        self.speed_integral = 0.0   # K_iv * integral of the speed error [rad/s^2]
        self.T_dis = 0.0            # last disturbance estimate [N m]
        self.accel_ref = 0.0        # last acceleration reference [rad/s^2]

    def reset(self) -> None:
        """Clear the observer, the speed integrator and the current PI."""
        self.dob.reset()
        self.current.reset()
        self.speed_integral = 0.0
        self.T_dis = 0.0
        self.accel_ref = 0.0

    def step_values(self, omega_ref: float, omega_m: float, i_a: float, i_max: float,
                    V_dc: float) -> ControlOutput:
        """One control period (Fig. 9-20 + current loop).

        Parameters
        ----------
        omega_ref : float
            Speed reference [rad/s].
        omega_m : float
            Measured speed [rad/s].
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
        """
        _check_common(omega_ref, omega_m, i_a, i_max, V_dc)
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
        v_ref = self.current.step(i_ref, i_a, omega_m, V_dc)
        self.dob.update(i_ref if self.dob_current == "reference" else i_a)
        return ControlOutput(v_ref=v_ref, i_ref=i_ref)

    def describe(self) -> dict[str, Any]:
        """Settings for the experiment description."""
        return {"kind": self.kind, "dt": self.dt, "K_v": self.K_v, "K_iv": self.K_iv, "g": self.dob.g,
                "omega_c": self.current.gains.omega_c, "Kp_i": self.current.gains.Kp_i,
                "Ki_i": self.current.gains.Ki_i, "dob_feedback": self.dob_feedback,
                "dob_current": self.dob_current, "J_n": self.machine.J, "K_tn": self.machine.Kt}


class SelfTuningSpeedController:
    """STR speed control based on inertia identification (seed 001, Fig. 9-23).

    Every control period ``T2 = dt`` the instantaneous speed observer (eqs. (9.41)-(9.47))
    gives the speed from the encoder angle read every ``T1 = K dt``; a two-degree-of-freedom
    PI speed controller on that speed feeds the IMC current loop. At every read-out the
    inertia identifier (eqs. (9.48)-(9.53)) takes the observed speed and the mean current
    reference of the section, and the speed PI is re-designed for :math:`\\hat J`
    (:meth:`~drive_control.dc_cascade.CascadeGains.design` pole placement: double pole at
    :math:`-\\omega_s` whatever the inertia). With ``adapt_observer`` the observer's model
    inertia follows :math:`\\hat J` as well.

    Parameters
    ----------
    machine : DCMachineParams or MachineSpec
        Nominal model (``J`` is the initial :math:`\\hat J`).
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
        Current-loop bandwidth [rad/s], default 2 pi 300.
    pole : float
        Observer error pole per read-out (Fig. 9-24: 0.6).
    identify : bool
        False keeps the nominal inertia (the fixed-gain comparison); the identifier still runs.
    adapt_observer : bool
        The observer uses :math:`\\hat J` (default True).
    J_bounds : tuple of float, optional
        ``(J_min, J_max)`` of the identifier [kg m^2]; default ``(max(J_n/10, 1.25 B_n/(2 omega_s)),
        10 J_n)``: below ``B_n/(2 omega_s)`` the pole placement has no solution (a speed jolt
        the identifier reads as a tiny inertia, e.g. a flywheel clutched in at rest, must
        not stop the controller).
    """

    kind = "str"

    def __init__(self, machine, dt: float, K: int = 50, M: int = 50, angle_resolution: float = 0.0,
                 omega_s: float = 2.0 * math.pi * 10.0, omega_c: float = 2.0 * math.pi * 300.0,
                 pole: float = 0.6, identify: bool = True, adapt_observer: bool = True,
                 J_bounds: tuple[float, float] | None = None):
        from drive_estimators.inertia_identifier import InertiaIdentifier
        from drive_estimators.instantaneous_speed_observer import InstantaneousSpeedObserver

        m = _params(machine)
        where = "self-tuning speed controller"
        self.machine = m
        self.dt = positive_parameter(where, "dt", dt)
        self.omega_s = positive_parameter(where, "omega_s", omega_s)
        self.identify = _flag(where, "identify", identify)
        self.adapt_observer = _flag(where, "adapt_observer", adapt_observer)
        self.observer = InstantaneousSpeedObserver(m.J, m.Kt, self.dt, K, pole, angle_resolution, B_n=m.B)
        # the pole placement needs Kp_w = (2 J omega_s - B)/Kt > 0 (CascadeGains.design):
        # below J = B/(2 omega_s) no re-design exists; the identifier's estimate is bounded
        # 25 % above that (Kp_w >= B/(4 Kt), so the set-point weight b_w stays finite)
        J_feasible = 1.25 * m.B / (2.0 * self.omega_s)
        lo, hi = J_bounds if J_bounds is not None else (max(m.J / 10.0, J_feasible), m.J * 10.0)
        if self.identify and lo < J_feasible:
            raise ParameterError(f"{where} J_bounds: J_min = {lo:.4g} kg m^2 is below 1.25 B_n/(2 omega_s) = "
                                 f"{J_feasible:.4g} kg m^2, where no speed PI places the poles at -omega_s")
        self.identifier = InertiaIdentifier(m.Kt, self.observer.T1, M, J_init=m.J, J_min=lo, J_max=hi)
        self.current = _CurrentLoop(m, positive_parameter(where, "omega_c", omega_c), self.dt)
        if not self.omega_s < 0.5 * self.current.gains.omega_c:
            raise ParameterError(f"{where} omega_s: {omega_s:g} rad/s must be < omega_c/2")
        self.speed_pi = PI(0.0, 0.0, name="speed PI")
        self.J_used = m.J
        self._design(m.J)
        self.reset()

    def _design(self, J: float) -> None:
        """Pole-placement speed PI for inertia ``J`` (CascadeGains.design, speed part)."""
        m = dataclasses.replace(self.machine, J=J)
        g = CascadeGains.design(m, omega_c=self.current.gains.omega_c, omega_s=self.omega_s)
        pi = self.speed_pi
        pi.Kp, pi.Ki, pi.T_t = g.Kp_w, g.Ki_w, g.Kp_w / g.Ki_w
        self.b_w = g.b_w
        self.J_used = J

    def reset(self) -> None:
        """Clear the observer, the identifier, both PIs; back to the nominal inertia."""
        self.observer.reset()
        self.observer.set_inertia(self.machine.J)
        self.identifier.reset()
        self.current.reset()
        self.speed_pi.reset()
        self._design(self.machine.J)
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
        the inertia; the observer's speed is biased while its :math:`J_n` is wrong). Their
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
                T_B = self.machine.B * 0.5 * (self.omega_count + w_prev)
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

    def step_values(self, omega_ref: float, theta_m: float, i_a: float, i_max: float,
                    V_dc: float) -> ControlOutput:
        """One control period ``T2``.

        Parameters
        ----------
        omega_ref : float
            Speed reference [rad/s].
        theta_m : float
            Encoder angle [rad] (read by the observer every ``T1``).
        i_a : float
            Measured armature current [A].
        i_max : float
            Current limit [A], >= 0.
        V_dc : float
            DC link [V], > 0.

        Returns
        -------
        ControlOutput
            ``v_ref`` [V], ``i_ref`` [A].
        """
        check_finite_inputs("self-tuning speed controller", theta_m=theta_m)
        _check_common(omega_ref, 0.0, i_a, i_max, V_dc)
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
        v_ref = self.current.step(i_ref, i_a, w, V_dc)
        self._i_prev = i_ref
        return ControlOutput(v_ref=v_ref, i_ref=i_ref)

    def describe(self) -> dict[str, Any]:
        """Settings for the experiment description."""
        o = self.observer
        return {"kind": self.kind, "dt": self.dt, "T1": o.T1, "K": o.K, "M": self.identifier.M,
                "pole": o.pole, "gamma1": o.gamma1, "gamma2": o.gamma2, "omega_s": self.omega_s,
                "omega_c": self.current.gains.omega_c, "identify": self.identify,
                "adapt_observer": self.adapt_observer, "J_n": self.machine.J}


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
