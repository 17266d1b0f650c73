"""Position- and speed-sensorless angle estimation of a sinusoidal brushless motor (surface PMSM):
seed 001 (Ohnishi, Matsui, Hori 1997) §9.3.1, the voltage-model estimator, eqs. (9.16)-(9.18),
and the current-model estimator, eqs. (9.19)-(9.23), Figs. 9-12 and 9-13.

The controller works in a fictitious frame (gamma, delta) at the estimated electrical angle
``theta_c``; the actual rotor frame (d, q) is at ``theta``, ``Delta theta = theta - theta_c``
(Fig. 9-12). The OCR text lost most of the equations; reconstructed with standard dq theory
(amplitude-invariant, ``L = L_d = L_q``, EMF constant ``K_E`` = the magnet flux linkage):

* (9.16) the motor seen in (gamma, delta), ``p = d/dt``::

      v_gd = [[R + pL, -L w_c], [L w_c, R + pL]] i_gd + K_E w [-sin D, cos D]

* (9.17) the same model with the frames coincident (``D = 0``, speed ``w_c``), and (9.18)
  their gamma-axis difference ``Delta v_gamma = v_gamma - v_gamma,M = -K_E w sin D ~
  -K_E w D``, with the rule "if ``Delta v_gamma > 0`` then ``theta_c`` decreases, if ``< 0``
  it increases (for clockwise rotation)".

  Computed here in the stationary frame, where it is free of the frame-rotation terms: the
  back-EMF of the period, ``e = v - R i - L di/dt`` (:func:`emf_estimate`, period mean with
  the current linear between samples), projected on the estimated axes at the mid-period
  angle: ``Delta v_gamma = e . (cos theta_c, sin theta_c)`` (the model's gamma axis carries no
  EMF), ``Delta v_delta = e . (-sin theta_c, cos theta_c) - K_E w_c``. The rule is a
  phase-locked loop (:class:`VoltageModelAngleEstimator`): ``eps = -Delta v_gamma sgn(w_c) /
  (K_E max(|w_c|, w_min)) ~ sin D``, ``w_c = K_p eps + K_i integral(eps)``,
  ``theta_c = integral(w_c)`` (``K_p = 2 zeta w_n``, ``K_i = w_n^2``): the sign rule of the
  seed made proportional, with the loop gain normalised by the speed so the bandwidth is
  ``w_n`` at any speed above ``w_min``.

* (9.19)-(9.21) the current model: the model current one period ahead from the measured
  current, the applied voltage and the model speed ``w_M`` with ``D = 0``
  (``i_M(n) = i(n-1) + T/L [v - R i(n-1) - e_M]``, ``e_M = K_E w_M (-sin theta_c, cos
  theta_c)``), and the current error ``Delta i = i - i_M``, which in (gamma, delta) is
  ``(K_E T / L) [w sin D, w_M - w cos D] ~ (K_E T/L) [w D, w_M - w]``: "the current errors of
  each component correspond to position and speed errors". (9.22)-(9.23)
  (:class:`CurrentModelAngleEstimator`)::

      e_w        = -L/(K_E T) Delta i_delta  ~ w cos D - w_M          (speed error)
      x(n)       = x(n-1) + T K_wi e_w                                 (speed: PI on e_w)
      w_M(n)     = w_M(n-1) + T (K_w e_w + x(n))
      theta_c(n) = theta_c(n-1) + T (w_M + K_theta eps_theta),
      eps_theta  = L/(K_E T) Delta i_gamma sgn(w_M) / max(|w_M|, w_min) ~ sin D

  The speed comes from the EMF magnitude (delta error), the angle from its direction
  (gamma error). The seed's text keeps only the structure of (9.23); with ``K_wi = 0`` it is
  a first-order speed loop (``w_M`` integrates ``e_w`` at rate ``K_w``): speed lag ``a / K_w``
  and angle error ``a / (K_w K_theta)`` under a constant electrical acceleration ``a`` -- the
  loop that lost lock on a speed step with the FOC closed on it (docs/pmsm.md: the lag lowers
  the fed-back speed, the controller keeps accelerating, and through ``cos D`` in the delta
  error the angle error lowers the model speed further, into a false equilibrium
  ``w_M ~ w cos D``, ``K_theta (w / w_M) sin D ~ w - w_M`` at ``D ~ 1.3 rad``). With the
  integral ``K_wi > 0`` the speed correction is type 2 (:func:`current_model_design`): the
  linearised loop (``D`` small, ``|w| > w_min``) is::

      w_M / w = (K_w s + K_wi) / (s^2 + K_w s + K_wi),   D = (w - w_M) / (s + K_theta)

  which follows a constant acceleration without a speed or angle error in steady state.

Both need the EMF, so neither sees the angle at standstill (the seed's minimum speed is
60 r/min of 1200). The EMF alone cannot tell ``(theta, w)`` from ``(theta + pi, -w)``; the
direction of rotation is therefore given (``direction`` = +1 or -1; the seed's rule is stated
"for clockwise rotation"), which makes the wrong solution unstable. Below, ``sgn(w)`` stands
for that direction. Pure, plain floats; one
:meth:`step` per control period with the stationary-frame current samples at its two ends
and the period's mean voltage. All angles and speeds are electrical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.machines import PMSMParams

__all__ = ["emf_estimate", "VoltageModelAngleEstimator", "CurrentModelAngleEstimator", "CurrentModelGains",
           "current_model_design", "wrap"]


def wrap(x: float) -> float:
    """Angle wrapped to ``[-pi, pi)`` [rad]."""
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def _vec(name: str, v) -> tuple[float, float]:
    try:
        a, b = float(v[0]), float(v[1])
    except (TypeError, ValueError, IndexError):
        raise InputError(f"brushless sensorless: {name} must be two numbers, got {v!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise InputError(f"brushless sensorless: {name} must be finite, got {v!r}")
    return a, b


def emf_estimate(dt: float, i_prev: tuple, i_now: tuple, v_mean: tuple, R: float,
                 L: float) -> tuple[float, float]:
    """Mean back-EMF over one period, stationary frame: ``v - R i - L di/dt`` [V] (eq. (9.16)).

    Parameters
    ----------
    dt : float
        Period [s].
    i_prev, i_now : (float, float)
        ``(i_alpha, i_beta)`` at the start and end of the period [A].
    v_mean : (float, float)
        Mean applied ``(v_alpha, v_beta)`` over the period [V].
    R, L : float
        Model resistance [ohm] and inductance [H].
    """
    a0, b0 = _vec("i_prev", i_prev)
    a1, b1 = _vec("i_now", i_now)
    va, vb = _vec("v_mean", v_mean)
    return (va - 0.5 * R * (a0 + a1) - L * (a1 - a0) / dt,
            vb - 0.5 * R * (b0 + b1) - L * (b1 - b0) / dt)


class _AngleEstimator:
    where = "sensorless"

    def __init__(self, params: PMSMParams, dt: float, omega_min: float, theta0: float,
                 L: float | None, R: float | None, Ke: float | None, direction: int = 1,
                 omega0: float = 0.0):
        if direction not in (1, -1) or isinstance(direction, bool):
            raise ParameterError(f"{self.where}: direction must be +1 or -1, got {direction!r}")
        self.direction = float(direction)
        if not isinstance(params, PMSMParams):
            raise ParameterError(f"{self.where}: expected PMSMParams, got {type(params).__name__}")
        vals = {"dt": dt, "omega_min": omega_min,
                "L": params.Lq if L is None else L, "R": params.R if R is None else R,
                "Ke": params.psi_pm if Ke is None else Ke}
        for name, v in vals.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{self.where}: {name} must be a finite number > 0, got {v!r}")
        if isinstance(theta0, bool) or not isinstance(theta0, (int, float)) or not math.isfinite(theta0):
            raise ParameterError(f"{self.where}: theta0 must be a finite angle [rad], got {theta0!r}")
        self.params = params
        self.dt, self.omega_min = float(dt), float(omega_min)
        self.L, self.R, self.Ke = float(vals["L"]), float(vals["R"]), float(vals["Ke"])
        self.theta = float(theta0)      # theta_c, electrical, unwrapped [rad]
        if isinstance(omega0, bool) or not isinstance(omega0, (int, float)) or not math.isfinite(omega0):
            raise ParameterError(f"{self.where}: omega0 must be a finite speed [rad/s], got {omega0!r}")
        self.omega = float(omega0)      # electrical speed estimate [rad/s]
        self.error = (0.0, 0.0)         # the (gamma, delta) error signals of the last period

    @property
    def omega_m(self) -> float:
        """Mechanical speed estimate [rad/s]."""
        return self.omega / self.params.p

    def _norm(self, w: float) -> float:
        """``direction / max(|w|, w_min)``: the direction of rotation is given (module docstring)."""
        return self.direction / max(abs(w), self.omega_min)


class VoltageModelAngleEstimator(_AngleEstimator):
    """Voltage-model angle and speed estimator, seed 001 eqs. (9.16)-(9.18) (module docstring).

    Parameters
    ----------
    params : PMSMParams
        Nominal machine (``L``, ``R``, ``K_E = psi_pm`` unless given).
    dt : float
        Period [s].
    omega_n, zeta : float
        Natural frequency [rad/s] and damping of the angle loop.
    omega_min : float
        Electrical speed below which the loop gain is no longer raised [rad/s].
    theta0 : float
        Initial angle estimate (electrical) [rad].
    L, R, Ke : float, optional
        Model parameters (detuning), default the nominal ones.
    direction : {1, -1}
        Direction of rotation (module docstring).
    omega0 : float
        Initial electrical speed estimate [rad/s] (a flying start: started at 0 well above
        the loop's bandwidth, the estimate slips and may not capture the speed).
    """

    where = "voltage-model estimator"

    def __init__(self, params: PMSMParams, dt: float, omega_n: float = 200.0, zeta: float = 0.8,
                 omega_min: float = 20.0, theta0: float = 0.0, L: float | None = None,
                 R: float | None = None, Ke: float | None = None, direction: int = 1,
                 omega0: float = 0.0):
        super().__init__(params, dt, omega_min, theta0, L, R, Ke, direction, omega0)
        for name, v in (("omega_n", omega_n), ("zeta", zeta)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{self.where}: {name} must be a finite number > 0, got {v!r}")
        self.K_p, self.K_i = 2.0 * zeta * omega_n, omega_n * omega_n
        self.integral = self.omega

    def step(self, i_prev, i_now, v_mean) -> tuple[float, float]:
        """Advance over one period; returns ``(theta_c, omega_c)`` (electrical) at its end.

        Parameters
        ----------
        i_prev, i_now : (float, float)
            ``(i_alpha, i_beta)`` at the start and end of the period [A].
        v_mean : (float, float)
            Mean applied ``(v_alpha, v_beta)`` over the period [V].
        """
        ea, eb = emf_estimate(self.dt, i_prev, i_now, v_mean, self.R, self.L)
        th = self.theta + 0.5 * self.omega * self.dt           # mid-period estimated angle
        c, s = math.cos(th), math.sin(th)
        dv_g = c * ea + s * eb                                   # (9.18): -K_E w sin(D)
        dv_d = -s * ea + c * eb - self.Ke * self.omega
        self.error = (dv_g, dv_d)
        eps = -dv_g * self._norm(self.omega) / self.Ke           # ~ sin(D)
        self.integral += self.K_i * eps * self.dt
        self.omega = self.K_p * eps + self.integral
        self.theta += self.omega * self.dt
        return self.theta, self.omega


@dataclass(frozen=True)
class CurrentModelGains:
    """Gains of the current model's corrections (9.22)-(9.23) (module docstring).

    Attributes
    ----------
    K_theta : float
        Angle correction rate of (9.22) [1/s].
    K_omega : float
        Proportional speed correction rate of (9.23) [1/s].
    K_omega_i : float
        Integral speed correction of (9.23) [1/s^2] (0: the first-order speed loop).
    """

    K_theta: float
    K_omega: float
    K_omega_i: float = 0.0

    def linearised_response(self, t, a):
        """Speed error ``w - w_M`` [rad/s] and angle error ``D`` [rad] of the linearised loop
        (module docstring) at the times ``t`` [s] (from 0, uniform) for the electrical
        acceleration ``a`` [rad/s^2] of the rotor, from steady state at ``t = 0``: a number (a
        constant acceleration from ``t = 0``) or its samples at ``t``. The transfer functions
        from the acceleration are ``s / (s^2 + K_w s + K_wi)`` and
        ``s / ((s^2 + K_w s + K_wi)(s + K_theta))``."""
        import numpy as np
        from scipy import signal

        t = np.asarray(t, dtype=float)
        u = np.broadcast_to(np.asarray(a, dtype=float), t.shape)
        den = [1.0, self.K_omega, self.K_omega_i]
        _, e_w, _ = signal.lsim(([1.0, 0.0], den), u, t)
        _, d, _ = signal.lsim(([1.0, 0.0], np.polymul(den, [1.0, self.K_theta])), u, t)
        return e_w, d


#: peak of ``t^2 exp(-t) / 2``, the angle error of the designed loop per ``a / omega_n^2``
_PEAK_SHAPE = 2.0 * math.exp(-2.0)


def current_model_design(a_max: float, angle_error: float = 0.1) -> CurrentModelGains:
    """Type-2 tuning of the current model's corrections (9.22)-(9.23) for an acceleration.

    On the linearised loop (module docstring) with a double speed pole and the angle pole at
    the same place, ``K_w = 2 w_n``, ``K_wi = w_n^2``, ``K_theta = w_n``, a constant electrical
    acceleration ``a`` setting in from steady state gives the speed error
    ``a t exp(-w_n t)`` (peak ``a / (e w_n)`` at ``t = 1/w_n``) and the angle error
    ``D(t) = a t^2 exp(-w_n t) / 2`` (peak ``2 e^-2 a / w_n^2 = 0.271 a / w_n^2`` at
    ``t = 2/w_n``), both back to zero in steady state. So
    ``w_n = sqrt(2 e^-2 a_max / angle_error)``; the speed error's peak stays below ``K_theta``
    (the angle correction cannot pull out: ``|sin D| <= 1``) for any ``a_max < e w_n^2``.

    Parameters
    ----------
    a_max : float
        Largest electrical acceleration to follow [rad/s^2] (the current limit's:
        ``p (k_t i_max - T_L) / J``).
    angle_error : float
        Peak angle error allowed under ``a_max`` [rad] (electrical).
    """
    for name, v in (("a_max", a_max), ("angle_error", angle_error)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ParameterError(f"current-model design: {name} must be a finite number > 0, got {v!r}")
    if angle_error >= 0.5:
        raise ParameterError(f"current-model design: angle_error must be < 0.5 rad (the loop is linearised "
                             f"in D), got {angle_error!r}")
    w_n = math.sqrt(_PEAK_SHAPE * a_max / angle_error)
    return CurrentModelGains(K_theta=w_n, K_omega=2.0 * w_n, K_omega_i=w_n * w_n)


class CurrentModelAngleEstimator(_AngleEstimator):
    """Current-model angle and speed estimator, seed 001 eqs. (9.19)-(9.23) (module docstring).

    Parameters
    ----------
    params : PMSMParams
        Nominal machine.
    dt : float
        Period [s].
    K_theta : float
        Angle correction rate of (9.22) [1/s].
    K_omega : float
        Proportional speed correction rate of (9.23) [1/s].
    K_omega_i : float
        Integral speed correction of (9.23) [1/s^2]; 0 is the first-order speed loop
        (:func:`current_model_design` gives a type-2 tuning).
    omega_min, theta0, L, R, Ke, direction, omega0 :
        As :class:`VoltageModelAngleEstimator`.
    """

    where = "current-model estimator"

    def __init__(self, params: PMSMParams, dt: float, K_theta: float = 200.0, K_omega: float = 100.0,
                 omega_min: float = 20.0, theta0: float = 0.0, L: float | None = None,
                 R: float | None = None, Ke: float | None = None, direction: int = 1,
                 omega0: float = 0.0, K_omega_i: float = 0.0):
        super().__init__(params, dt, omega_min, theta0, L, R, Ke, direction, omega0)
        for name, v in (("K_theta", K_theta), ("K_omega", K_omega)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{self.where}: {name} must be a finite number > 0, got {v!r}")
        if isinstance(K_omega_i, bool) or not isinstance(K_omega_i, (int, float)) \
                or not (math.isfinite(K_omega_i) and K_omega_i >= 0):
            raise ParameterError(f"{self.where}: K_omega_i must be a finite number >= 0, got {K_omega_i!r}")
        if K_omega * dt >= 1.0:
            raise ParameterError(f"{self.where}: K_omega dt must be < 1 (got {K_omega * dt!r})")
        # the discrete speed loop z^2 - (2 - K_omega dt - K_omega_i dt^2) z + 1 - K_omega dt (Jury)
        if K_omega_i * dt * dt >= 4.0 - 2.0 * K_omega * dt:
            raise ParameterError(f"{self.where}: K_omega_i dt^2 must be < 4 - 2 K_omega dt (the discrete speed "
                                 f"loop is unstable otherwise; got K_omega_i = {K_omega_i!r}, K_omega = {K_omega!r})")
        self.K_theta, self.K_omega, self.K_omega_i = float(K_theta), float(K_omega), float(K_omega_i)
        self.omega_integral = 0.0       # x of (9.23): the integral speed correction [rad/s^2]

    @classmethod
    def with_gains(cls, params: PMSMParams, dt: float, gains: CurrentModelGains, **kw) -> "CurrentModelAngleEstimator":
        """The estimator with ``gains`` (e.g. :func:`current_model_design`); ``kw`` as the constructor."""
        if not isinstance(gains, CurrentModelGains):
            raise ParameterError(f"current-model estimator: expected CurrentModelGains, got {type(gains).__name__}")
        return cls(params, dt, K_theta=gains.K_theta, K_omega=gains.K_omega, K_omega_i=gains.K_omega_i, **kw)

    def step(self, i_prev, i_now, v_mean) -> tuple[float, float]:
        """Advance over one period; returns ``(theta_c, omega_M)`` (electrical) at its end.

        Parameters as :meth:`VoltageModelAngleEstimator.step`.
        """
        a0, b0 = _vec("i_prev", i_prev)
        a1, b1 = _vec("i_now", i_now)
        va, vb = _vec("v_mean", v_mean)
        dt, L, R = self.dt, self.L, self.R
        th = self.theta + 0.5 * self.omega * dt
        c, s = math.cos(th), math.sin(th)
        em = self.Ke * self.omega
        # (9.20): the model current one period ahead from the measured i(n-1), D = 0
        ia_m = a0 + dt / L * (va - R * a0 + s * em)
        ib_m = b0 + dt / L * (vb - R * b0 - c * em)
        da, db = a1 - ia_m, b1 - ib_m
        di_g = c * da + s * db                                   # (9.21): (K_E T/L) w sin(D)
        di_d = -s * da + c * db                                  # (K_E T/L)(w_M - w cos D)
        self.error = (di_g, di_d)
        k = L / (self.Ke * dt)
        # (9.23): model speed from the delta error (PI); (9.22): angle from the gamma error
        e_w = -k * di_d                                          # ~ w cos(D) - w_M
        if self.K_omega_i:
            self.omega_integral += self.K_omega_i * dt * e_w
            self.omega += dt * (self.K_omega * e_w + self.omega_integral)
        else:
            self.omega -= self.K_omega * dt * k * di_d           # first order (the same arithmetic as before)
        eps = k * di_g * self._norm(self.omega)
        self.theta += dt * (self.omega + self.K_theta * eps)
        return self.theta, self.omega
