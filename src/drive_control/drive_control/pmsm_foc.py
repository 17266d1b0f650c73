"""Field-oriented control of the surface PMSM with ``i_d = 0`` and a speed loop (seed 003).

The "classical" controller the paper compares its proposals against (Grčar et al. 2001,
Sec. II): a cascade of a speed PI and two rotor-frame current PIs.

* **Angle and speed** from the encoder: ``theta_e = p theta_m`` (encoder zero on the magnet's
  d axis, as the rig's plant defines it), the speed loop's feedback is the measured speed.
* **Speed PI** (:class:`drive_control.pi.PI`, back-calculation anti-windup):
  ``omega* - omega_m -> i_q*``, limited to ``+-min(i_max, i_q limit of the protection)``;
  ``i_d* = 0`` (no reluctance torque in a surface machine, no field weakening).
* **Current PIs** in the rotor frame with decoupling and back-EMF feed-forward, from the
  nominal model ``u_d = R i_d + L_d di_d/dt - omega_e L_q i_q``,
  ``u_q = R i_q + L_q di_q/dt + omega_e L_d i_d + omega_e psi_pm``:

  .. math::

      u_d^* = PI_d(i_d^* - i_d) - \\omega_e L_q i_q, \\qquad
      u_q^* = PI_q(i_q^* - i_q) + \\omega_e L_d i_d + \\omega_e \\psi_{pm}

  (measured currents in the decoupling terms). Gains by pole-zero cancellation:
  ``Kp = omega_c L``, ``Ki = omega_c R`` (first-order current loop of bandwidth ``omega_c``).
* **Voltage limit** ``|u| <= V_dc/sqrt(3)`` (the inverter's linear range), d-axis priority
  (:func:`drive_control.irfoc.limit_voltage`); each current PI's integrator tracks the voltage
  really commanded minus its feed-forward (anti-windup on the realised output).
* **Angle advance**: the inverter holds the average voltage in the stationary frame over the
  period while the rotor turns by ``omega_e dt``; the dq voltage is rotated back with
  ``theta_e + omega_e dt / 2`` (the mid-period angle), so its period mean in the rotor frame
  is the commanded one to ``O((omega_e dt)^2)``.

Speed-loop gains: ``Kp = J omega_s / k_t``, ``Ki = Kp omega_s / 4`` (PI zero a quarter of the
crossover), ``k_t = 3/2 p psi_pm``. The measured speed of the rig's encoder is a 1 ms window
difference (about 1.5 rad/s per count at 4096 counts/rev), so the default ``omega_s`` is kept
modest (120 rad/s: a 1.9 N m load step at standstill dips the speed by about 7 rad/s, a
0 -> 100 rad/s step overshoots by 2.5 % and is within 1 % after about 0.2 s; the
quantisation puts about 0.05 N m rms of torque noise on the shaft).

**Options (seed 003, the proposed controller; :mod:`drive_control.pmsm_torque_control`)**:

* ``torque_control`` = :class:`~drive_control.pmsm_torque_control.FeedbackLinearisingTorqueControl`:
  the speed PI's output becomes the torque reference ``t_ref = k_t i_q*`` (the same PI as the
  classical cascade: "parameters of PI speed controller are the same in both cases") and the
  q-axis voltage is the feedback-linearising law (17)-(18) on the estimated flux coefficients
  (``flux``, ``R_hat`` of :meth:`PMSMFOCController.compute_output`) instead of the q-current
  PI; the reported ``i_q_ref`` is the current that gives ``t_ref`` with the estimated flux,
  ``t_ref / (c Psi^_q(theta_e))``. The d axis keeps its PI (``i_d = 0``). The current limit
  acts on the torque reference (``|t_ref| <= k_t i_lim``); the current the law drives differs
  from ``t_ref / k_t`` by the flux ratio ``psi_pm / Psi^_q(theta_e)`` (a few percent here).
* ``cogging`` = :class:`~drive_control.pmsm_torque_control.CoggingCompensator`: the
  compensation ``Delta t_c = -g t^_c(theta_m)`` (20) is added to the torque reference (before
  the classical ``i_q* = t_ref / k_t`` or the law (17)); its estimate adapts with the speed
  error ``omega_m - omega*`` (23) in :meth:`PMSMFOCController.update`.

**Torque control** (``torque_ref`` of :meth:`PMSMFOCController.compute_output`): no speed
loop; the torque reference is turned into ``i_q* = t* / k_t`` with the nominal ``k_t`` or an
identified one (``k_t``: seed 001's torque-sensorless torque control, Fig. 9-6, where the
identified EMF constant corrects the current reference as the magnets heat), limited to
``+-i_lim``.

Conventions (``docs/architecture.md``): two-phase ``compute_output``/``update`` with the
realised output, plain floats, :class:`~drive_core.errors.InputError` naming a non-finite
input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from drive_core.errors import InputError, ParameterError
from drive_core.machines import PMSMParams
from drive_core.pmsm_params import EMFCoefficients

from .irfoc import clarke, inverse_clarke, inverse_park, limit_voltage, park
from .pi import PI
from .pmsm_torque_control import CoggingCompensator, FeedbackLinearisingTorqueControl

__all__ = ["PMSMFOCConfig", "PMSMFOCController", "PMSMFOCOutput"]

_SQRT3 = math.sqrt(3.0)


def _finite(name: str, value) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name}: must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{name}: must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class PMSMFOCConfig:
    """Gains and limits of :class:`PMSMFOCController` (SI units).

    Attributes
    ----------
    Kp_w, Ki_w : float
        Speed PI [A s/rad], [A/rad].
    Kp_d, Ki_d, Kp_q, Ki_q : float
        Current PIs [V/A], [V/(A s)].
    i_max : float
        Current limit of the speed PI's output [A] (peak phase current = |i_dq|).
    V_dc : float
        DC-link voltage [V]; the voltage vector is limited to ``V_dc/sqrt(3)``.
    decoupling : bool
        Apply the cross-coupling and back-EMF feed-forward.
    angle_advance : bool
        Rotate the voltage with the mid-period angle.
    """

    Kp_w: float
    Ki_w: float
    Kp_d: float
    Ki_d: float
    Kp_q: float
    Ki_q: float
    i_max: float
    V_dc: float
    decoupling: bool = True
    angle_advance: bool = True

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in (bool, "bool"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ParameterError(f"pmsm_foc.{f.name}: must be a finite number >= 0, got {v!r}")
        if not self.i_max > 0 or not self.V_dc > 0:
            raise ParameterError(f"pmsm_foc: i_max and V_dc must be > 0 (got {self.i_max!r}, {self.V_dc!r})")

    @classmethod
    def for_machine(cls, params: PMSMParams, V_dc: float, i_max: float, current_bw: float = 3000.0,
                    speed_bw: float = 120.0, **overrides) -> "PMSMFOCConfig":
        """Design from the nominal machine: current bandwidth ``current_bw`` [rad/s] (pole-zero
        cancellation) and speed crossover ``speed_bw`` [rad/s]; ``overrides`` set fields."""
        if not isinstance(params, PMSMParams):
            raise ParameterError(f"pmsm_foc: expected PMSMParams, got {type(params).__name__}")
        for name, v in (("current_bw", current_bw), ("speed_bw", speed_bw)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"pmsm_foc.{name}: must be finite and > 0 rad/s, got {v!r}")
        kt = 1.5 * params.p * params.psi_pm
        Kp_w = params.J * speed_bw / kt
        cfg = cls(Kp_w=Kp_w, Ki_w=Kp_w * speed_bw / 4.0,
                  Kp_d=current_bw * params.Ld, Ki_d=current_bw * params.R,
                  Kp_q=current_bw * params.Lq, Ki_q=current_bw * params.R,
                  i_max=float(i_max), V_dc=float(V_dc))
        unknown = sorted(set(overrides) - {f.name for f in fields(cls)})
        if unknown:
            raise ParameterError(f"pmsm_foc: unknown gain(s) {', '.join(unknown)}")
        return replace(cfg, **overrides) if overrides else cfg


@dataclass(frozen=True)
class PMSMFOCOutput:
    """One period's result (all at ``t_k``)."""

    v_a: float
    v_b: float
    v_c: float
    u_d: float
    u_q: float
    i_d: float
    i_q: float
    i_d_ref: float
    i_q_ref: float
    T_ref: float
    theta_e: float
    omega_m: float
    voltage_limited: bool
    t_hat: float = math.nan       # estimated torque c Psi^_q i_q (feedback-linearising law) [N m]
    cogging_compensation: float = 0.0   # Delta t_c added to the torque reference [N m]


class PMSMFOCController:
    """Speed-controlled FOC with ``i_d = 0`` (module docstring).

    Parameters
    ----------
    params : PMSMParams
        Nominal machine model (``R``, ``Ld``, ``Lq``, ``psi_pm``, ``p``).
    config : PMSMFOCConfig
    torque_control : FeedbackLinearisingTorqueControl, optional
        The proposed q-axis law (17)-(18) instead of the q-current PI (module docstring).
    cogging : CoggingCompensator, optional
        Adaptive cogging compensation (20)-(23) added to the torque reference.
    """

    def __init__(self, params: PMSMParams, config: PMSMFOCConfig,
                 torque_control: FeedbackLinearisingTorqueControl | None = None,
                 cogging: CoggingCompensator | None = None):
        if not isinstance(params, PMSMParams):
            raise ParameterError(f"pmsm_foc: expected PMSMParams, got {type(params).__name__}")
        if not isinstance(config, PMSMFOCConfig):
            raise ParameterError(f"pmsm_foc: expected PMSMFOCConfig, got {type(config).__name__}")
        if torque_control is not None and not isinstance(torque_control, FeedbackLinearisingTorqueControl):
            raise ParameterError(f"pmsm_foc: torque_control must be FeedbackLinearisingTorqueControl, "
                                 f"got {type(torque_control).__name__}")
        if cogging is not None and not isinstance(cogging, CoggingCompensator):
            raise ParameterError(f"pmsm_foc: cogging must be CoggingCompensator, got {type(cogging).__name__}")
        self.params = params
        self.config = config
        self.torque_control = torque_control
        self.cogging = cogging
        self.nominal_flux = EMFCoefficients(0.0, 0.0, params.psi_pm, 0.0, 0.0)
        self.kt = 1.5 * params.p * params.psi_pm
        self.u_max = config.V_dc / _SQRT3
        c = config
        self.speed_pi = PI(c.Kp_w, c.Ki_w, -c.i_max, c.i_max, name="pmsm_foc.speed_pi")
        self.d_pi = PI(c.Kp_d, c.Ki_d, name="pmsm_foc.d_pi")
        self.q_pi = PI(c.Kp_q, c.Ki_q, name="pmsm_foc.q_pi")
        self._pending = None
        self.last_output: PMSMFOCOutput | None = None

    def reset(self) -> None:
        """Clear the integrators (gates blocked: no wind-up, clean restart)."""
        self.speed_pi.reset()
        self.d_pi.reset()
        self.q_pi.reset()
        if self.torque_control is not None:
            self.torque_control.reset()
        self._pending = None

    def compute_output(self, omega_ref: float, i_a: float, i_b: float, i_c: float,
                       theta_m: float, omega_m: float, dt: float,
                       i_q_limit: float | None = None, flux: EMFCoefficients | None = None,
                       R_hat: float | None = None, torque_ref: float | None = None,
                       k_t: float | None = None) -> PMSMFOCOutput:
        """The voltage references for the period from the samples at ``t_k``.

        Parameters
        ----------
        omega_ref : float
            Speed reference [rad/s].
        i_a, i_b, i_c : float
            Measured phase currents [A].
        theta_m, omega_m : float
            Measured mechanical angle [rad] and speed [rad/s] (encoder).
        dt : float
            Control period [s] (angle advance).
        i_q_limit : float, optional
            The protection's current limit [A] (``|i_q*| <= min(i_max, i_q_limit)``).
        flux : EMFCoefficients, optional
            Estimated EMF-flux coefficients for the law (17) (default: the nominal
            ``psi_pm``, no harmonics).
        R_hat : float, optional
            Model resistance for (17) [ohm] (default: the nominal ``R``).
        torque_ref : float, optional
            Torque reference [N m]: torque control, the speed PI is bypassed (``omega_ref``
            unused).
        k_t : float, optional
            Torque constant for ``i_q* = torque_ref / k_t`` [N m/A] (default the nominal
            ``3/2 p psi_pm``); torque control only.

        Raises
        ------
        InputError
            For a non-finite input (named).
        """
        w_ref = _finite("pmsm_foc: omega_ref", omega_ref)
        ia = _finite("pmsm_foc: i_a", i_a)
        ib = _finite("pmsm_foc: i_b", i_b)
        ic = _finite("pmsm_foc: i_c", i_c)
        th_m = _finite("pmsm_foc: theta_m", theta_m)
        w = _finite("pmsm_foc: omega_m", omega_m)
        P, c = self.params, self.config
        i_lim = c.i_max
        if i_q_limit is not None:
            i_lim = min(i_lim, max(_finite("pmsm_foc: i_q_limit", i_q_limit), 0.0))
        th_e = P.p * th_m
        w_e = P.p * w
        i_d, i_q = park(*clarke(ia, ib, ic), th_e)
        e_w = w_ref - w
        d_tc = 0.0
        if torque_ref is None:
            i_q_pi = self.speed_pi.compute_output(e_w, -i_lim, i_lim)
            i_q_t = i_q_pi               # torque reference in current units, t_ref = k_t i_q_t
            if self.cogging is not None:
                d_tc = self.cogging.compensation(th_m, w)
                i_q_t = min(max(i_q_pi + d_tc / self.kt, -i_lim), i_lim)
            T_ref = self.kt * i_q_t
        else:
            kt = self.kt if k_t is None else _finite("pmsm_foc: k_t", k_t)
            if not kt > 0.0:
                raise InputError(f"pmsm_foc: k_t must be > 0 N m/A, got {k_t!r}")
            i_q_pi = None
            i_q_t = min(max(_finite("pmsm_foc: torque_ref", torque_ref) / kt, -i_lim), i_lim)
            T_ref = kt * i_q_t
        i_d_ref = 0.0
        e_d = i_d_ref - i_d
        ff_d = -w_e * P.Lq * i_q if c.decoupling else 0.0
        u_d = self.d_pi.compute_output(e_d) + ff_d
        t_hat = math.nan
        if self.torque_control is None:
            i_q_ref = i_q_t
            e_q = i_q_ref - i_q
            ff_q = w_e * P.Ld * i_d + w_e * P.psi_pm if c.decoupling else 0.0
            u_q = self.q_pi.compute_output(e_q) + ff_q
        else:
            fl = self.torque_control.compute(T_ref, i_d, i_q, w_e, th_e,
                                             self.nominal_flux if flux is None else flux,
                                             P.R if R_hat is None else R_hat, dt)
            e_q, ff_q, u_q, i_q_ref, t_hat = 0.0, 0.0, fl.u_q, fl.i_q_ref, fl.t_hat
        u_d, u_q, limited = limit_voltage(u_d, u_q, self.u_max)
        th_v = th_e + 0.5 * w_e * dt if c.angle_advance else th_e
        va, vb, vc = inverse_clarke(*inverse_park(u_d, u_q, th_v))
        self._pending = (e_w, i_q_pi, e_d, e_q, u_d - ff_d, u_q - ff_q, -e_w, th_m, w)
        out = PMSMFOCOutput(va, vb, vc, u_d, u_q, i_d, i_q, i_d_ref, i_q_ref, T_ref,
                            th_e, w, limited, t_hat, d_tc)
        self.last_output = out
        return out

    def update(self, dt: float) -> None:
        """Advance the integrators with what was commanded (after :meth:`compute_output`)."""
        if self._pending is None:
            raise InputError("pmsm_foc.update: call compute_output first")
        e_w, i_q_pi, e_d, e_q, ud_pi, uq_pi, w_err, th_m, w = self._pending
        if i_q_pi is not None:           # speed control (not torque control)
            self.speed_pi.update(dt, e_w, i_q_pi)
        self.d_pi.update(dt, e_d, ud_pi)
        if self.torque_control is None:
            self.q_pi.update(dt, e_q, uq_pi)
        if self.cogging is not None and i_q_pi is not None:
            self.cogging.update(dt, w_err, th_m, w)
        self._pending = None
