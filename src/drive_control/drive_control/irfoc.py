"""Sensorless indirect rotor-flux-oriented control with the "simulated motor" (seed 000, §II).

Seed 000 (Durán et al. 2006, ``shared/seeds/000_5ea011426aee482d.txt``), section II
"Control scheme", Fig. 2. The extract garbles eq. (1); it is rebuilt here from the text and
the standard rotor-flux-oriented (RFOC) model in the frame of the rotor magnetising-current
vector :math:`i_{mr} = \\psi_r / L_m` (Leonhard's form, which the extract's symbols follow):

.. math::

    \\sigma T_s\\,p i_d + i_d &= \\frac{u_d + \\omega_{mr}\\sigma L_s i_q
        - (1-\\sigma) L_s\\,p|i_{mr}|}{R_s}                              && (1a) \\\\
    \\sigma T_s\\,p i_q + i_q &= \\frac{u_q - \\omega_{mr}\\sigma L_s i_d
        - (1-\\sigma) L_s\\,\\omega_{mr}|i_{mr}|}{R_s}                   && (1b) \\\\
    T_r\\,p|i_{mr}| + |i_{mr}| &= i_d                                    && (1c) \\\\
    \\omega_{mr} = p\\,\\theta_{mr} &= P\\omega_m + \\frac{i_q}{T_r |i_{mr}|}  && (1d) \\\\
    \\tfrac32 P \\frac{L_m^2}{L_r} |i_{mr}|\\, i_q &= T_L + J p\\omega_m + B\\omega_m
        + T_f(\\omega_m)                                                 && (1e)

with :math:`p = d/dt`, :math:`P` the pole *pairs* (``params.p``), :math:`\\omega_m` the
mechanical speed [rad/s], :math:`T_s = L_s/R_s`, :math:`T_r = L_r/R_r`,
:math:`\\sigma = 1 - L_m^2/(L_s L_r)` (so :math:`\\sigma T_s` is the transient stator time
constant and :math:`(1-\\sigma)L_s = L_m^2/L_r`). Equations (1a)-(1d) are exact for the
linear T-circuit (derivation in ``docs/irfoc.md``). Assumptions where the extract is silent:

* amplitude-invariant Clarke/Park transform (dq currents are phase-current amplitudes), hence
  the factor 3/2 in the torque (1e); ``p`` in ``InductionMachineParams`` is pole pairs;
* the friction :math:`T_f` of Fig. 1 is viscous + Coulomb + static (breakaway) friction,
  Karnopp stick/slip at standstill (as ``drive_plant.dc_motor``), with an optional Stribeck
  decay from ``T_static`` to ``T_coulomb`` (``omega_stribeck`` > 0);
* positive load torque opposes positive rotation (rig contract).

:class:`SimulatedMotor` integrates (1) driven by the voltage references and the estimated
load torque ("simulated motor", Fig. 2). The load torque is adapted by a controller (a
lead filter and a PI, designed on the loop's linearisation in
:mod:`drive_control.irfoc_design`) on :math:`i_q^{meas} - i_q^{sim}` (measured currents
transformed with the simulated flux angle): if the simulated motor carries too little load
it runs too fast, its slip and hence its :math:`i_q` are smaller than the real ones, and the
controller raises :math:`\\hat T_L`.

:class:`IRFOCController` closes the loops of Fig. 2 on the simulated motor's estimates:
flux PI (:math:`|i_{mr}|^* - |i_{mr}| \\to i_d^*`), speed PI
(:math:`\\omega^* - \\hat\\omega_m \\to i_q^*`, plus the load feed-forward
:math:`\\hat T_L/(K_t|i_{mr}|)`, limited by the protection's ``i_q`` limit),
and the current ("torque") PIs whose outputs correct the target voltages computed from
(1a)-(1b) in steady state (the RFOC decoupling / feed-forward); the voltage vector is limited
to the inverter's hexagon (overmodulation, :func:`limit_voltage_hexagon`) or to its linear
range :math:`V_{dc}/\\sqrt3`. The measured speed is an input for
logging only: it never enters the control law.

Compiled: the arithmetic of a period (:meth:`IRFOCController.compute_output`,
:meth:`~IRFOCController.update`, the simulated motor, the PIs) is
:func:`drive_control.irfoc_kernels.irfoc_output` / :func:`~drive_control.irfoc_kernels.irfoc_update`
on the flat state :data:`~drive_control.irfoc_kernels.CTRL_STATE`; these classes validate,
hold the state and call them, as the fused composed run (:mod:`drive_rig.fused_im`) does.

Conventions (``docs/architecture.md``): explicit state, two-phase
``compute_output``/``update`` with the realised (applied) voltage, time as an argument,
:class:`~drive_core.errors.InputError` naming any non-finite input, plain floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from drive_core.transforms import clarke, inverse_clarke, inverse_park, park  # noqa: F401 - re-exported
from drive_core.errors import InputError, ParameterError
from drive_core.machines import InductionMachineParams

from . import irfoc_kernels as irk
from .irfoc_kernels import limit_voltage_hexagon as _limit_voltage_hexagon
from .pi import PI

__all__ = ["SimulatedMotor", "SimulatedMotorState", "IRFOCConfig", "IRFOCController",
           "IRFOCOutput", "flux_reference", "clarke", "inverse_clarke", "park", "inverse_park",
           "limit_voltage", "limit_voltage_hexagon", "line_voltages"]

_SQRT3 = math.sqrt(3.0)
_TWO_PI = 2.0 * math.pi


def _finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{name}: must be finite, got {value!r}")
    return v


def _positive_param(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ParameterError(f"{name}: must be finite and > 0, got {value!r}")
    return v


def _wrap(theta: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (theta + math.pi) % _TWO_PI - math.pi


# --------------------------------------------------------------------------- transforms

# clarke, inverse_clarke, park, inverse_park: drive_core.transforms (imported above)


def limit_voltage(u_d: float, u_q: float, u_max: float) -> tuple[float, float, bool]:
    """Limit the voltage vector to the circle ``|u| <= u_max`` with d-axis priority.

    The d component (flux) is kept up to ``u_max``; the q component gets what remains,
    ``|u_q| <= sqrt(u_max^2 - u_d^2)``. Returns ``(u_d, u_q, limited)`` [V].
    """
    return irk._limit_circle(float(u_d), float(u_q), float(u_max))


def line_voltages(x_alpha: float, x_beta: float) -> tuple[float, float, float]:
    """Line-to-line voltages ``(v_ab, v_bc, v_ca)`` [V] of an amplitude-invariant vector."""
    h = 0.5 * _SQRT3 * x_beta
    return 1.5 * x_alpha - h, _SQRT3 * x_beta, -1.5 * x_alpha - h


def limit_voltage_hexagon(u_d: float, u_q: float, theta: float,
                          V_dc: float) -> tuple[float, float, bool]:
    """Limit a dq voltage to the two-level inverter's hexagon, d-axis priority (overmodulation).

    Over one PWM period a two-level inverter on the DC link ``V_dc`` realises, as its
    average, any stator voltage vector whose three line-to-line voltages lie within
    ``+-V_dc`` (the hexagon of the six active vectors, radius ``2/3 V_dc`` at the vertices,
    ``V_dc/sqrt(3)`` at the side centres; SVPWM's zero-sequence injection uses the whole
    range). The circle ``V_dc/sqrt(3)`` inscribed in it is the linear range of a *rotating*
    vector; beyond it (overmodulation zone I) the average vector of each period is still
    exact, the rotating fundamental gains up to the hexagon and low-order harmonics appear.

    The vector ``(u_d, u_q)`` is turned to the stationary frame at ``theta`` [rad]; the d part
    is kept up to the hexagon, the q part gets the range that remains (each line voltage is
    linear in ``u_q``, so the admissible ``u_q`` is an interval computed in closed form).

    Parameters
    ----------
    u_d, u_q : float
        Voltage in the frame at ``theta`` [V].
    theta : float
        Frame angle [rad] (the angle the voltage is applied at).
    V_dc : float
        DC-link voltage [V], > 0.

    Returns
    -------
    (u_d, u_q, limited) : (float, float, bool)

    Compiled: :func:`drive_control.irfoc_kernels.limit_voltage_hexagon`.
    """
    return _limit_voltage_hexagon(float(u_d), float(u_q), float(theta), float(V_dc))


def flux_reference(omega_m: float, imr_rated: float, omega_base: float) -> float:
    """Rotor magnetising-current reference with field weakening (seed 000, §II).

    .. math:: |i_{mr}|^* = |i_{mr}|_{rated}\\,\\min\\bigl(1, \\omega_{base}/|\\omega_m|\\bigr)

    "The rotor-flux reference decreases in inverse proportion to the speed of rotation in the
    field-weakening region, while it is constant and equal to rated rotor flux in the base
    speed region."

    Parameters
    ----------
    omega_m : float
        Speed of rotation [rad/s] (mechanical; the controller passes its estimate).
    imr_rated : float
        Rated rotor magnetising current [A] (rated rotor flux / ``Lm``).
    omega_base : float
        Base speed [rad/s], > 0.

    Returns
    -------
    float
        ``|i_mr|*`` [A].
    """
    w = abs(omega_m)
    if w <= omega_base:
        return imr_rated
    return imr_rated * omega_base / w


# --------------------------------------------------------------------------- simulated motor

@dataclass
class SimulatedMotorState:
    """State of :class:`SimulatedMotor` (SI units).

    ``i_d``, ``i_q`` [A] stator current in the rotor-flux frame; ``imr`` [A] rotor
    magnetising current ``|i_mr| = psi_r/Lm``; ``theta_mr`` [rad] its angle (wrapped);
    ``omega_m`` [rad/s] mechanical speed; ``stuck`` shaft held by static friction.
    """

    i_d: float = 0.0
    i_q: float = 0.0
    imr: float = 0.0
    theta_mr: float = 0.0
    omega_m: float = 0.0
    stuck: bool = True


class SimulatedMotor:
    """The paper's sensorless speed estimator: eq. (1) driven by ``u_d*, u_q*`` and ``T_L_est``.

    Parameters
    ----------
    params : InductionMachineParams
        Nominal machine model (``Rs, Rr, Lls, Llr, Lm, p, J, B, T_coulomb, T_static``).
        ``Rs``, ``Rr`` and ``Lr`` can be changed every step with :meth:`set_parameters`.
    load_Kp : float
        Proportional gain of the load-torque adaptation [N m / A].
    load_Ki : float
        Integral gain of the load-torque adaptation [N m / (A s)].
    T_L_max : float
        Limit of the load-torque estimate, ``|T_L_est| <= T_L_max`` [N m].
    load_wz, load_wp : float
        Zero and pole [rad/s] of a lead filter ``(1 + s/w_z)/(1 + s/w_p)`` on the ``i_q``
        mismatch ahead of the PI (Tustin at the control period); 0 (default): no lead, the
        plain PI. Design: :meth:`IRFOCConfig.for_machine` and :mod:`drive_control.irfoc_design`.
    omega_stribeck : float
        Stribeck speed [rad/s] of the friction decay from ``T_static`` to ``T_coulomb``;
        0 (default): Karnopp friction, ``T_static`` only at standstill.
    static_friction : bool
        ``False`` drops the Coulomb and static friction from (1e) (viscous only): the
        "without static friction" variant of the paper's Fig. 11.
    imr_min : float
        Floor of ``|i_mr|`` in the slip term of (1d) [A] (the flux is zero at start).
    n_sub : int
        RK4 substeps per control period.
    """

    def __init__(self, params: InductionMachineParams, load_Kp: float, load_Ki: float,
                 T_L_max: float = 30.0, omega_stribeck: float = 0.0, static_friction: bool = True,
                 imr_min: float = 1e-3, n_sub: int = 1, load_wz: float = 0.0, load_wp: float = 0.0):
        if not isinstance(params, InductionMachineParams):
            raise ParameterError(f"SimulatedMotor.params: must be InductionMachineParams, got {type(params).__name__}")
        if load_wz or load_wp:
            _positive_param("SimulatedMotor.load_wz", load_wz)
            _positive_param("SimulatedMotor.load_wp", load_wp)
        self.load_wz, self.load_wp = float(load_wz), float(load_wp)
        self._lead_dt = None
        self._lead_c = (1.0, 0.0, 0.0)
        self._y_prev = self._z_prev = 0.0
        self._z = 0.0
        self.params = params
        self.Lm = params.Lm
        self.Lls = params.Lls
        self.P = params.p
        self.J = params.J
        self.B = params.B
        self.T_c = params.T_coulomb if static_friction else 0.0
        self.T_s = params.T_breakaway if static_friction else 0.0
        self.omega_stribeck = float(omega_stribeck)
        if not (math.isfinite(self.omega_stribeck) and self.omega_stribeck >= 0.0):
            raise ParameterError(f"SimulatedMotor.omega_stribeck: must be >= 0, got {omega_stribeck!r}")
        self.imr_min = _positive_param("SimulatedMotor.imr_min", imr_min)
        if not (isinstance(n_sub, int) and n_sub >= 1):
            raise ParameterError(f"SimulatedMotor.n_sub: must be an integer >= 1, got {n_sub!r}")
        self.n_sub = n_sub
        self.load_pi = PI(load_Kp, load_Ki, -abs(T_L_max), abs(T_L_max), name="load_torque_PI")
        self.Rs = self.Rr = self.Lr = 0.0
        self.set_parameters(Rs=params.Rs, Rr=params.Rr, Lr=params.Lr)
        self.state = SimulatedMotorState()
        self.T_L_est = 0.0
        self._e_iq = 0.0
        self.T_e = 0.0

    # -- parameters -------------------------------------------------------------------
    def set_parameters(self, Rs: float | None = None, Rr: float | None = None,
                       Lr: float | None = None) -> None:
        """Update the model parameters (global estimator: thermal and deep-bar models).

        Parameters
        ----------
        Rs : float, optional
            Stator resistance [ohm] (thermal model, stator temperature).
        Rr : float, optional
            Rotor resistance referred to the stator [ohm] (deep-bar model at the rotor
            temperature and slip frequency).
        Lr : float, optional
            Rotor self inductance ``Lm + Llr`` [H], > ``Lm`` (deep-bar leakage).
        """
        if Rs is not None:
            self.Rs = _positive_param("SimulatedMotor.Rs", Rs)
        if Rr is not None:
            self.Rr = _positive_param("SimulatedMotor.Rr", Rr)
        if Lr is not None:
            Lr = _positive_param("SimulatedMotor.Lr", Lr)
            if not Lr > self.Lm:
                raise ParameterError(f"SimulatedMotor.Lr: must be > Lm = {self.Lm} H, got {Lr!r}")
            self.Lr = Lr
        if not hasattr(self, "_sp"):
            #: parameter vector of the compiled substep (drive_control.irfoc_kernels.SIM_FIELDS)
            self._sp = np.array([self.P, 0.0, self.imr_min, 0.0, 0.0, 0.0, self.B, self.T_c, self.T_s,
                                 self.omega_stribeck, 0.0, self.J, self.Lls, self.Lm], dtype=float)
        irk.sim_motor_parameters(self.Rs, self.Rr, self.Lr, self._sp)
        sp = self._sp
        self.Ls = self.Lls + self.Lm
        self.sigma = 1.0 - self.Lm * self.Lm / (self.Ls * self.Lr)
        self.sigma_Ls = float(sp[4])
        self.Lm2_Lr = float(sp[5])                           # (1 - sigma) Ls
        self.Tr = float(sp[1])
        self.Kt = float(sp[10])                              # T_e = Kt |imr| i_q  (1e)

    # -- model --------------------------------------------------------------------------
    def omega_mr(self, i_q: float | None = None, imr: float | None = None,
                 omega_m: float | None = None) -> float:
        """Rotor-flux angular speed ``omega_mr = P omega_m + i_q/(Tr |imr|)`` [rad/s], eq. (1d)."""
        s = self.state
        i_q = s.i_q if i_q is None else i_q
        imr = s.imr if imr is None else imr
        omega_m = s.omega_m if omega_m is None else omega_m
        return self.P * omega_m + i_q / (self.Tr * max(imr, self.imr_min))

    def torque(self) -> float:
        """Electromagnetic torque ``T_e = 3/2 P Lm^2/Lr |imr| i_q`` [N m], left side of (1e)."""
        return self.Kt * self.state.imr * self.state.i_q

    # -- two-phase step -----------------------------------------------------------------
    def _lead_coefficients(self, dt: float) -> tuple[float, float, float]:
        """Tustin coefficients ``(b0, b1, a1)`` of ``(1 + s/w_z)/(1 + s/w_p)``:
        ``z_k = b0 y_k + b1 y_{k-1} - a1 z_{k-1}``."""
        if dt != self._lead_dt:
            cz, cp = 2.0 / (dt * self.load_wz), 2.0 / (dt * self.load_wp)
            self._lead_c = ((1.0 + cz) / (1.0 + cp), (1.0 - cz) / (1.0 + cp), (1.0 - cp) / (1.0 + cp))
            self._lead_dt = dt
        return self._lead_c

    def compute_output(self, i_q_meas: float, dt: float | None = None) -> float:
        """Load-torque estimate for this period from the ``i_q`` mismatch.

        .. math:: \\hat T_L = \\mathrm{PI}\\bigl(\\mathrm{lead}(i_q^{meas} - i_q^{sim})\\bigr)

        Parameters
        ----------
        i_q_meas : float
            Measured q current [A], transformed with the simulated angle ``theta_mr``.
        dt : float, optional
            Control period [s] (needed with the lead filter).

        Returns
        -------
        float
            ``T_L_est`` [N m], used in (1e) over the coming period.
        """
        i_q_meas = _finite("SimulatedMotor.i_q_meas", i_q_meas)
        if self.load_wz and (dt is None or not dt > 0.0):
            raise InputError(f"SimulatedMotor.compute_output: the lead filter needs dt > 0, got {dt!r}")
        cp = self.kernel_parameters(dt)
        xc = self.kernel_state()
        ok = irk.load_adaptation(xc, cp, i_q_meas)
        self.set_kernel_state(xc)
        if not ok:
            raise InputError(f"{self.load_pi.name}: non-finite error {self._z!r}")
        return self.T_L_est

    # -- compiled state -----------------------------------------------------------------
    def kernel_parameters(self, dt: float | None = None) -> np.ndarray:
        """The load-adaptation and substep fields of
        :data:`drive_control.irfoc_kernels.CTRL_FIELDS` (the rest 0; the lead's Tustin
        coefficients at ``dt``)."""
        cp = np.zeros(len(irk.CTRL_FIELDS))
        pi = self.load_pi
        cp[20:27] = (pi.Kp, pi.Ki, pi.T_t, 1.0 if pi.anti_windup else 0.0, pi.u_max,
                     1.0 if self.load_wz else 0.0, float(self.n_sub))
        if self.load_wz:
            cp[27:30] = self._lead_coefficients(dt)
        return cp

    def kernel_state(self) -> np.ndarray:
        """:data:`drive_control.irfoc_kernels.CTRL_STATE` (the controller's PIs 0)."""
        s = self.state
        return np.array([0.0, 0.0, 0.0, 0.0, self.load_pi.integral, s.i_d, s.i_q, s.imr,
                         s.theta_mr, s.omega_m, 1.0 if s.stuck else 0.0, self._y_prev,
                         self._z_prev, self._z, self._e_iq, self.T_L_est, self.T_e])

    def set_kernel_state(self, xc: np.ndarray) -> None:
        """Take the simulated motor's part of :data:`~drive_control.irfoc_kernels.CTRL_STATE` back."""
        v = xc.tolist()
        self.load_pi.integral = v[4]
        s = self.state
        s.i_d, s.i_q, s.imr, s.theta_mr, s.omega_m = v[5:10]
        s.stuck = v[10] != 0.0
        self._y_prev, self._z_prev, self._z, self._e_iq, self.T_L_est, self.T_e = v[11:17]

    def update(self, dt: float, u_d: float, u_q: float) -> None:
        """Integrate eq. (1) over one period with ``u_d, u_q`` [V] and ``T_L_est`` held.

        The electrical states (1a)-(1d) and the speed (1e) are integrated together by RK4
        with the friction mode frozen over each substep (sliding direction, or stuck); the
        end state is checked for a zero crossing of the speed (clamped to 0: stick) or, when
        stuck, for the breakaway ``|T_e - T_L| > T_static``.

        Parameters
        ----------
        dt : float
            Period [s], > 0.
        u_d, u_q : float
            Voltage applied over the period in the simulated rotor-flux frame [V].
        """
        if not dt > 0.0 or not math.isfinite(dt):
            raise InputError(f"SimulatedMotor.dt: must be finite and > 0 s, got {dt!r}")
        u_d = _finite("SimulatedMotor.u_d", u_d)
        u_q = _finite("SimulatedMotor.u_q", u_q)
        xc = self.kernel_state()
        irk.sim_motor_update(xc, self.kernel_parameters(dt if self.load_wz else None), self._sp,
                             float(dt), u_d, u_q)
        self.set_kernel_state(xc)

    def reset(self, state: SimulatedMotorState | None = None, T_L_est: float = 0.0) -> None:
        """Restart from ``state`` (default: at rest, unmagnetised) with ``T_L_est`` [N m]."""
        self.state = SimulatedMotorState() if state is None else replace(state)
        self.load_pi.reset(float(T_L_est))
        self.T_L_est = float(T_L_est)
        self._e_iq = 0.0
        self._y_prev = self._z_prev = self._z = 0.0


# --------------------------------------------------------------------------- controller

@dataclass(frozen=True)
class IRFOCConfig:
    """Gains and limits of :class:`IRFOCController` (SI units).

    Use :meth:`for_machine` for gains designed from the nominal parameters.

    Attributes
    ----------
    imr_rated : float
        Rated rotor magnetising current ``|i_mr|`` [A] (flux reference in the base range).
    omega_base : float
        Base speed [rad/s mechanical]; field weakening above it.
    flux_Kp, flux_Ki : float
        Flux PI ``|i_mr|* - |i_mr| -> i_d*`` [A/A], [A/(A s)].
    speed_Kp, speed_Ki : float
        Speed PI ``omega* - omega_est -> i_q*`` [A s/rad], [A/rad].
    current_Kp, current_Ki : float
        Current (torque) PIs ``i_dq* - i_dq_meas -> u_dq`` correction [V/A], [V/(A s)];
        both 0 gives the pure RFOC feed-forward (target voltages from (1) only).
    load_Kp, load_Ki : float
        Load-torque adaptation of the simulated motor [N m/A], [N m/(A s)] (the PI after
        the lead filter).
    load_wz, load_wp : float
        Lead filter of the adaptation [rad/s] (0: none), see :class:`SimulatedMotor`.
    i_d_max : float
        Upper limit of ``i_d*`` [A] (lower limit 0).
    i_max : float
        Stator current vector limit [A]: ``|i_q*| <= sqrt(i_max^2 - i_d*^2)``.
    i_q_max : float
        Default ``i_q`` limit [A] when the protection gives none.
    V_dc : float
        Default DC-link voltage [V].
    overmodulation : bool
        True (default): the voltage is limited to the inverter's hexagon (line-to-line
        voltages within ``+-V_dc``, :func:`limit_voltage_hexagon`); False: to the linear-range
        circle ``V_dc/sqrt(3)`` (:func:`limit_voltage`). Both with d-axis priority.
    T_L_max : float
        Limit of the load-torque estimate [N m].
    omega_stribeck, static_friction, n_sub
        Passed to :class:`SimulatedMotor`.
    load_feedforward : bool
        Add the load-torque estimate to the speed PI's output,
        ``i_q* = PI_speed + T_L_est/(Kt |i_mr|)`` (disturbance feed-forward; the PI integrates
        only the rest): True (default), so a change of the estimated load changes ``i_q*`` at
        once (seed 000 §VI.D: "when the torque is released, the quadrature component is also
        suddenly changed by the control"). False: the plain speed PI.
    anti_windup : bool
        ``False`` disables the back-calculation in the flux, speed and current PIs (tests).
    angle_compensation : bool
        Rotate the dq voltage to alpha-beta at ``theta_mr + omega_mr dt/2`` (the mean angle
        over the period in which the held voltage is applied).
    """

    imr_rated: float
    omega_base: float
    flux_Kp: float
    flux_Ki: float
    speed_Kp: float
    speed_Ki: float
    current_Kp: float
    current_Ki: float
    load_Kp: float
    load_Ki: float
    i_d_max: float
    i_max: float
    i_q_max: float
    V_dc: float = 556.0
    overmodulation: bool = True
    T_L_max: float = 30.0
    omega_stribeck: float = 0.0
    static_friction: bool = True
    n_sub: int = 1
    load_wz: float = 0.0
    load_wp: float = 0.0
    load_feedforward: bool = True
    anti_windup: bool = True
    angle_compensation: bool = True

    @classmethod
    def for_machine(cls, params: InductionMachineParams, imr_rated: float, omega_base: float,
                    i_max: float, V_dc: float = 556.0, speed_bw: float = 40.0,
                    flux_bw: float = 30.0, current_bw: float = 1000.0, load_bw: float = 20.0,
                    load_kp: float = 0.1, load_design: str = "lead", load_crossover: float = 250.0,
                    load_lead: float = 10.0, load_integral_ratio: float = 10.0,
                    load_design_speed: float | None = None,
                    **overrides) -> "IRFOCConfig":
        """Gains by pole placement on the nominal model.

        * current PIs (IMC on ``sigma Ls p + Rs``): ``Kp = sigma Ls w_c``, ``Ki = Rs w_c``;
        * flux PI (on ``1/(Tr p + 1)``, (1c)): ``Kp = Tr w_f``, ``Ki = w_f``;
        * speed PI (on ``Kt |imr| / (J p)``, (1e)): ``Kp = J w_s / (Kt imr)``, ``Ki = Kp w_s/4``;
        * load-torque adaptation (``load_design``). Its loop ``L = C(s) G(s)`` is the
          real-minus-simulated motor fed with the same voltage, the linearised voltage-fed
          machine (:mod:`drive_control.irfoc_design`): static gain ``~1/(Kt imr)``, a lightly
          damped electromechanical mode near 95-100 rad/s (damping 0.1), then -40 dB/decade.

          - ``"lead"`` (default): ``C = K (1 + s/w_z)/(1 + s/w_p) (1 + w_i/s)``, crossover
            ``w_c = load_crossover`` (250 rad/s, 2.5x above the mode) with the lead
            centred on it (``w_z = w_c/sqrt(a)``, ``w_p = w_c sqrt(a)``, ``a = load_lead``
            = 10: +55 deg, which the -130 deg of ``G`` there needs), ``w_i = w_c /
            load_integral_ratio``, and ``K`` such that ``|C G|(j w_c) = 1`` at
            ``load_design_speed`` (default 0.7 ``omega_base``), no load. On the AEG set:
            peak speed mismatch 3.3-4.2 r/min per N m of a sudden load step (PI: 13-15),
            closed-loop damping >= 0.16 from 100 to 1420 r/min, no load to rated
            (``tests/unit/test_irfoc_design.py``, ``docs/irfoc.md``).
          - ``"pi"``: ``Kp = k_L Kt imr``, ``Ki = Kt imr w_L`` (``load_kp``, ``load_bw``);
            any PI crossing above the mode undamps it, so it stays slow: 13-15 r/min per N m.

        Parameters
        ----------
        params : InductionMachineParams
            Nominal model.
        imr_rated : float
            Rated ``|i_mr|`` [A].
        omega_base : float
            Base speed [rad/s].
        i_max : float
            Current vector limit [A].
        V_dc : float
            DC-link voltage [V].
        speed_bw, flux_bw, current_bw, load_bw : float
            Design bandwidths [rad/s].
        load_kp : float
            Proportional factor ``k_L`` of the load-torque PI [-] (``load_design="pi"``).
        load_design : str
            ``"lead"`` or ``"pi"`` (see above).
        load_crossover, load_lead, load_integral_ratio : float
            Lead design: crossover [rad/s], lead ratio ``w_p/w_z`` [-], ``w_c/w_i`` [-].
        load_design_speed : float, optional
            Operating speed of the lead design [rad/s] (default ``0.7 omega_base``).
        **overrides
            Any other :class:`IRFOCConfig` field.
        """
        Ls, Lr = params.Ls, params.Lr
        sigma = 1.0 - params.Lm ** 2 / (Ls * Lr)
        Tr = Lr / params.Rr
        kT = 1.5 * params.p * params.Lm ** 2 / Lr * imr_rated   # N m / A of i_q at rated flux
        speed_Kp = params.J * speed_bw / kT
        values = dict(
            imr_rated=imr_rated, omega_base=omega_base,
            flux_Kp=Tr * flux_bw, flux_Ki=flux_bw,
            speed_Kp=speed_Kp, speed_Ki=speed_Kp * speed_bw / 4.0,
            current_Kp=sigma * Ls * current_bw, current_Ki=params.Rs * current_bw,
            load_Kp=load_kp * kT, load_Ki=kT * load_bw,
            i_d_max=min(1.5 * imr_rated, i_max), i_max=i_max,
            i_q_max=math.sqrt(max(i_max ** 2 - imr_rated ** 2, 0.0)), V_dc=V_dc)
        if load_design == "lead":
            values.update(_lead_design(params, imr_rated, load_crossover, load_lead, load_integral_ratio,
                                       0.7 * omega_base if load_design_speed is None else load_design_speed))
        elif load_design != "pi":
            raise ParameterError(f"IRFOCConfig.load_design: must be 'lead' or 'pi', got {load_design!r}")
        values.update(overrides)
        return cls(**values)


def _lead_design(params: InductionMachineParams, imr: float, w_c: float, a: float, r_i: float,
                 omega_m: float) -> dict:
    """Lead + PI load-torque adaptation with ``|C G|(j w_c) = 1`` (see ``for_machine``)."""
    import numpy as np

    from .irfoc_design import mismatch_dynamics

    for name, v in (("load_crossover", w_c), ("load_lead", a), ("load_integral_ratio", r_i),
                    ("load_design_speed", omega_m)):
        _positive_param(f"IRFOCConfig.{name}", v)
    A, B, C = mismatch_dynamics(params, omega_m, 0.0, imr)
    G = abs(C @ np.linalg.solve(1j * w_c * np.eye(5) - A, B))
    w_z, w_p, w_i = w_c / math.sqrt(a), w_c * math.sqrt(a), w_c / r_i
    lead = abs((1 + 1j * w_c / w_z) / (1 + 1j * w_c / w_p))
    pi = abs(1 + w_i / (1j * w_c))
    K = 1.0 / (G * lead * pi)
    return {"load_Kp": K, "load_Ki": K * w_i, "load_wz": w_z, "load_wp": w_p}


@dataclass(frozen=True, slots=True)
class IRFOCOutput:
    """One control period's output and internals (SI units).

    ``u_alpha, u_beta`` [V] stator voltage reference (stationary, amplitude-invariant);
    ``v_a, v_b, v_c`` [V] the same as phase references; ``u_d, u_q`` [V] in the simulated
    rotor-flux frame (after the limit); ``voltage_limited``; ``i_d_ref, i_q_ref`` [A];
    ``imr_ref, imr`` [A] reference and simulated ``|i_mr|``; ``omega_ref, omega_est`` [rad/s];
    ``T_L_est, T_e_est`` [N m]; ``theta_mr`` [rad]; ``omega_mr`` [rad/s]; ``i_d_meas,
    i_q_meas`` [A] measured currents in the simulated frame; ``i_d_sim, i_q_sim`` [A];
    ``i_q_limit`` [A] the limit applied to ``i_q*``; ``omega_meas`` [rad/s or NaN] the
    measured speed as given (verification/logging only); ``t`` [s].
    """

    t: float
    u_alpha: float
    u_beta: float
    v_a: float
    v_b: float
    v_c: float
    u_d: float
    u_q: float
    voltage_limited: bool
    i_d_ref: float
    i_q_ref: float
    imr_ref: float
    imr: float
    omega_ref: float
    omega_est: float
    T_L_est: float
    T_e_est: float
    theta_mr: float
    omega_mr: float
    i_d_meas: float
    i_q_meas: float
    i_d_sim: float
    i_q_sim: float
    i_q_limit: float
    omega_meas: float


class IRFOCController:
    """Sensorless IRFOC of seed 000 (Fig. 2) closing on the simulated motor's estimates.

    Parameters
    ----------
    params : InductionMachineParams
        Nominal (possibly detuned) machine model.
    config : IRFOCConfig
        Gains and limits.

    Notes
    -----
    Per period ``k`` (time ``t_k``), :meth:`compute_output`:

    1. ``i_dq_meas = park(clarke(i_abc), theta_mr)`` with the simulated angle;
    2. ``T_L_est = PI_L(lead(i_q_meas - i_q_sim))`` (simulated motor; lead optional);
    3. ``|i_mr|* = flux_reference(omega_est)``; ``i_d* = PI_flux(|i_mr|* - |i_mr|)`` in
       ``[0, i_d_max]``;
    4. ``i_q* = PI_speed(omega* - omega_est) + T_L_est/(Kt |i_mr|)`` (load feed-forward,
       optional) in ``+-min(i_q_limit, sqrt(i_max^2 - i_d*^2))``;
    5. target voltages from (1a)-(1b) in steady state (``p i_d = p i_q = 0``), with
       ``p|i_mr| = (i_d* - |i_mr|)/Tr`` from (1c):

       .. math::

           u_d^{ff} &= R_s i_d^* - \\omega_{mr}\\sigma L_s i_q^* + (1-\\sigma)L_s\\,p|i_{mr}| \\\\
           u_q^{ff} &= R_s i_q^* + \\omega_{mr}\\sigma L_s i_d^* + (1-\\sigma)L_s\\,\\omega_{mr}|i_{mr}|

       plus the current PIs ``PI_d(i_d* - i_d_meas)``, ``PI_q(i_q* - i_q_meas)``;
    6. the voltage limited to the inverter's hexagon (overmodulation; or the linear circle
       ``|u| <= V_dc/sqrt(3)``), d priority, rotated to alpha-beta with the simulated angle.

    :meth:`update` then advances every PI with what was realised (back-calculation
    anti-windup: the speed PI tracks the limited ``i_q*``, the current PIs the limited
    voltage) and integrates the simulated motor with the applied voltage.
    """

    def __init__(self, params: InductionMachineParams, config: IRFOCConfig):
        self.params = params
        self.config = config
        c = config
        for name in ("imr_rated", "omega_base", "i_d_max", "i_max", "i_q_max", "V_dc"):
            _positive_param(f"IRFOCConfig.{name}", getattr(c, name))
        aw = c.anti_windup
        self.motor = SimulatedMotor(params, c.load_Kp, c.load_Ki, c.T_L_max, c.omega_stribeck,
                                    c.static_friction, n_sub=c.n_sub, load_wz=c.load_wz,
                                    load_wp=c.load_wp)
        self.flux_pi = PI(c.flux_Kp, c.flux_Ki, 0.0, c.i_d_max, anti_windup=aw, name="flux_PI")
        self.speed_pi = PI(c.speed_Kp, c.speed_Ki, -c.i_q_max, c.i_q_max, anti_windup=aw, name="speed_PI")
        self.id_pi = PI(c.current_Kp, c.current_Ki, anti_windup=aw, name="i_d_PI")
        self.iq_pi = PI(c.current_Kp, c.current_Ki, anti_windup=aw, name="i_q_PI")
        self._pending: dict | None = None
        self.last_output: IRFOCOutput | None = None
        self.t_last: float | None = None

    def set_parameters(self, Rs: float | None = None, Rr: float | None = None,
                       Lr: float | None = None) -> None:
        """Update ``Rs`` [ohm], ``Rr`` [ohm], ``Lr`` [H] of the simulated motor and of the
        decoupling (global estimator, Fig. 5); see :meth:`SimulatedMotor.set_parameters`."""
        self.motor.set_parameters(Rs=Rs, Rr=Rr, Lr=Lr)

    @property
    def omega_est(self) -> float:
        """Estimated mechanical speed [rad/s] (the simulated motor's)."""
        return self.motor.state.omega_m

    def compute_output(self, t: float, omega_ref: float, i_a: float, i_b: float, i_c: float,
                       dt: float, i_q_limit: float | None = None, V_dc: float | None = None,
                       omega_meas: float | None = None, i_s_limit: float | None = None,
                       omega_fb: float | None = None, i_d_excitation: float = 0.0) -> IRFOCOutput:
        """Voltage reference for the period ``[t, t + dt)``; the state is not changed.

        Parameters
        ----------
        t : float
            Time of the measurements [s].
        omega_ref : float
            Speed reference [rad/s mechanical].
        i_a, i_b, i_c : float
            Measured phase currents at ``t`` [A].
        dt : float
            Control period [s] (for the angle compensation), > 0.
        i_q_limit : float, optional
            The protection's ``i_q`` limit [A], >= 0 (default ``config.i_q_max``).
        V_dc : float, optional
            Measured DC-link voltage [V], > 0 (default ``config.V_dc``).
        omega_meas : float, optional
            Measured (encoder) speed [rad/s]: verification and logging only, never used by
            the control law.
        i_s_limit : float, optional
            The protection's stator-current *vector* limit [A amplitude]: ``i_q*`` is capped at
            ``sqrt(i_s_limit^2 - i_d*^2)`` (default ``config.i_max``).
        omega_fb : float, optional
            Speed feedback of the speed PI [rad/s mechanical] (default: the simulated motor's
            ``omega_est``; e.g. seed 001's MRAS estimate (9.26), Fig. 9-15). The simulated
            motor, the field weakening and the flux angle keep their own estimate.
        i_d_excitation : float, optional
            Added to the flux PI's ``i_d*`` [A]: a persistently exciting d-axis component
            (seed 001 (9.27)-(9.31)), default 0.

        Returns
        -------
        IRFOCOutput
        """
        c = self.config
        t = _finite("IRFOCController.t", t)
        omega_ref = _finite("IRFOCController.omega_ref", omega_ref)
        i_a = _finite("IRFOCController.i_a", i_a)
        i_b = _finite("IRFOCController.i_b", i_b)
        i_c = _finite("IRFOCController.i_c", i_c)
        dt = _finite("IRFOCController.dt", dt)
        if not dt > 0.0:
            raise InputError(f"IRFOCController.dt: must be > 0 s, got {dt!r}")
        i_q_lim = c.i_q_max if i_q_limit is None else _finite("IRFOCController.i_q_limit", i_q_limit)
        if i_q_lim < 0.0:
            raise InputError(f"IRFOCController.i_q_limit: must be >= 0 A, got {i_q_limit!r}")
        V_dc = c.V_dc if V_dc is None else _finite("IRFOCController.V_dc", V_dc)
        if not V_dc > 0.0:
            raise InputError(f"IRFOCController.V_dc: must be > 0 V, got {V_dc!r}")
        w_meas = math.nan if omega_meas is None else _finite("IRFOCController.omega_meas", omega_meas)
        d_id = _finite("IRFOCController.i_d_excitation", i_d_excitation)

        i_vec = None if i_s_limit is None else _finite("IRFOCController.i_s_limit", i_s_limit)
        w_fb = None if omega_fb is None else _finite("IRFOCController.omega_fb", omega_fb)
        m = self.motor
        cp = self.kernel_parameters(dt)
        xc = self.kernel_state()
        o = np.empty(irk.N_CTRL_OUT)
        fault = irk.irfoc_output(xc, cp, m._sp, omega_ref, i_a, i_b, i_c, dt, i_q_lim, V_dc,
                                 0.0 if i_vec is None else i_vec, i_vec is not None,
                                 0.0 if w_fb is None else w_fb, w_fb is not None, d_id, o)
        self.set_kernel_state(xc)
        if fault:
            raise InputError(f"{irk.FAULT_NAMES[fault]}: non-finite output (inputs t = {t!r} s, "
                             f"omega_ref = {omega_ref!r}, i_abc = ({i_a!r}, {i_b!r}, {i_c!r}))")
        self._pending = o
        self._pending_dt = dt
        v = o.tolist()
        out = IRFOCOutput(t, *v[0:7], v[7] != 0.0, *v[8:12], omega_ref, *v[12:22], w_meas)
        self.last_output = out
        self.t_last = t
        return out

    # -- compiled state -----------------------------------------------------------------
    def kernel_parameters(self, dt: float) -> np.ndarray:
        """:data:`drive_control.irfoc_kernels.CTRL_FIELDS` for the period ``dt`` [s]."""
        c = self.config
        cp = self.motor.kernel_parameters(dt)
        f, w, i = self.flux_pi, self.speed_pi, self.id_pi
        cp[0:20] = (c.imr_rated, c.omega_base, c.i_max, c.i_q_max, float(c.load_feedforward),
                    float(c.angle_compensation), float(c.overmodulation),
                    f.Kp, f.Ki, f.T_t, float(f.anti_windup), f.u_max,
                    w.Kp, w.Ki, w.T_t, float(w.anti_windup), i.Kp, i.Ki, i.T_t, float(i.anti_windup))
        return cp

    def kernel_state(self) -> np.ndarray:
        """:data:`drive_control.irfoc_kernels.CTRL_STATE` (PIs and simulated motor)."""
        xc = self.motor.kernel_state()
        xc[0:4] = (self.flux_pi.integral, self.speed_pi.integral, self.id_pi.integral,
                   self.iq_pi.integral)
        return xc

    def set_kernel_state(self, xc: np.ndarray) -> None:
        """Take :data:`~drive_control.irfoc_kernels.CTRL_STATE` back."""
        (self.flux_pi.integral, self.speed_pi.integral, self.id_pi.integral,
         self.iq_pi.integral) = xc[0:4].tolist()
        self.motor.set_kernel_state(xc)

    def update(self, dt: float, u_alpha: float | None = None, u_beta: float | None = None) -> None:
        """Advance the PIs and the simulated motor over the period with the realised voltage.

        Parameters
        ----------
        dt : float
            Period [s], > 0.
        u_alpha, u_beta : float, optional
            Voltage really applied [V] (default: the reference of :meth:`compute_output`);
            e.g. the inverter's own limit or blocked gates (0, 0).
        """
        p = self._pending
        if p is None:
            raise InputError("IRFOCController.update: call compute_output first")
        dt = _finite("IRFOCController.dt", dt)
        if not dt > 0.0:
            raise InputError(f"IRFOCController.dt: must be finite and > 0 s, got {dt!r}")
        if u_alpha is None and u_beta is None:
            u_d, u_q = float(p[5]), float(p[6])
        elif u_alpha is None or u_beta is None:
            raise InputError("IRFOCController.update: give both u_alpha and u_beta or neither")
        else:
            u_al = _finite("IRFOCController.u_alpha", u_alpha)
            u_be = _finite("IRFOCController.u_beta", u_beta)
            u_d, u_q = park(u_al, u_be, float(p[30]))
        xc = self.kernel_state()
        irk.irfoc_update(xc, self.kernel_parameters(self._pending_dt), self.motor._sp, p, dt, u_d, u_q)
        self.set_kernel_state(xc)
        self._pending = None

    def step(self, t: float, omega_ref: float, i_a: float, i_b: float, i_c: float, dt: float,
             i_q_limit: float | None = None, V_dc: float | None = None,
             omega_meas: float | None = None, i_s_limit: float | None = None) -> IRFOCOutput:
        """:meth:`compute_output` then :meth:`update` with the reference applied as is."""
        out = self.compute_output(t, omega_ref, i_a, i_b, i_c, dt, i_q_limit, V_dc, omega_meas,
                                  i_s_limit)
        self.update(dt)
        return out
