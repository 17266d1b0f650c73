"""Pulsating-torque reduction for the PMSM (seed 003, Grčar et al. 2001, Secs. II-III).

Two pure cores, used as options of :class:`drive_control.pmsm_foc.PMSMFOCController`:

**Feedback-linearising torque controller, eqs. (14)-(18)** (:class:`FeedbackLinearisingTorqueControl`).
The q-axis model (14), signs restored for the rig's convention (the EMF ``omega_e Psi`` is a
voltage drop, :mod:`drive_estimators.pmsm_flux_estimator`):

.. math::

    L \\frac{di_q}{dt} = u_q - R i_q - \\omega_e L i_d - \\omega_e \\hat\\Psi_q(\\theta_e)

with the estimated EMF flux of eq. (10), ``Psi^_q = Psi^_q0 + Psi^_q6 cos 6theta_e +
Psi^_q12 cos 12theta_e`` (and ``Psi^_d`` likewise). The estimated torque (13) is
``t^_e = c Psi^_q i_q`` (``c = 3p/2``, ``i_d = 0``), so (15)-(16)

.. math::

    \\frac{d\\hat t_e}{dt} = c\\,i_q \\frac{d\\hat\\Psi_q}{dt}
      + \\frac{c \\hat\\Psi_q}{L}\\,(u_q - R i_q - \\omega_e L i_d - \\omega_e \\hat\\Psi_q)

and the input-output linearising voltage (17) makes ``d t^_e/dt = v_q``:

.. math::

    u_q = R i_q + \\omega_e L i_d + \\omega_e \\hat\\Psi_q
          + \\frac{L}{c \\hat\\Psi_q}\\Big(v_q - c\\,i_q \\frac{d\\hat\\Psi_q}{dt}\\Big),\\qquad
    \\frac{d\\hat\\Psi_q}{dt} = -\\omega_e (6 \\hat\\Psi_{q6} \\sin 6\\theta_e
                                          + 12 \\hat\\Psi_{q12} \\sin 12\\theta_e)

with the new input (18) ``v_q = k_pq e_te + k_dq de_te/dt``, ``e_te = t_ref - t^_e``. The torque
error then obeys ``(1 + k_dq) de_te/dt = -k_pq e_te`` (for a constant reference): whatever the
flux harmonics, the torque follows the reference with the time constant
``(1 + k_dq)/k_pq`` and the current ``i_q = t_ref / (c Psi^_q(theta_e))`` carries exactly the
ripple that cancels the harmonics. Choices the extract leaves open, stated:

* *Measured current for the model current.* In the rig's graph the estimator is a separate
  node whose output reaches the controller one period late (lag 1, like the protection
  limits); its model current ``i^_q`` of period ``k-1`` is stale, so the law uses the measured
  ``i_q`` at ``t_k`` (the model current converges to it within ``1/k_q`` = 1 ms: then
  ``e_iq = 0`` and the ``k_q e_iq`` term of (17) vanishes). The coefficients ``p^_Psi`` (slow)
  are those of ``t_{k-1}``.
* *Cross term kept.* (14) neglects ``omega_e L i_d``; it is added back (exact linearisation of
  the plant's eq. (2), as the classical FOC's decoupling).
* *Sampled implementation.* The voltage is held over the period ``[t_k, t_{k+1}]`` while the
  rotor turns by ``omega_e dt``; the flux terms (``Psi^_q``, its derivative, ``omega_e Psi^_q``)
  are evaluated at the mid-period angle ``theta_e + omega_e dt/2``, the torque error at
  ``t_k``.
* *Derivative term.* In the linearised loop ``de_te/dt = dt_ref/dt - v_q`` exactly, so (18) is
  solved for ``v_q`` rather than differentiating the (noisy, sampled) torque estimate:
  ``v_q = (k_pq e_te + k_dq dt_ref/dt) / (1 + k_dq)`` with ``dt_ref/dt`` the backward
  difference of the reference. (A backward difference of ``e_te`` in the sampled loop gives
  ``e_{k+1} = (1 - k_pq dt - k_dq) e_k + k_dq e_{k-1}``, unstable for ``k_dq >= 1``.) The
  sampled torque error then decays by ``1 - k_pq dt/(1 + k_dq)`` per period.
* *Resistance*: ``R^`` of the estimator's current model (nominal, or the online estimate (26)).

**Adaptive feed-forward cogging compensation, eqs. (19)-(23)** (:class:`CoggingCompensator`).
The cogging model (19) ``t_c = w(theta_m)^T p``, ``w = [cos k_1 theta_m, sin k_1 theta_m, ...]``
with known orders ``k_nu`` (``nu lcm(Ns, 2p)`` per mechanical revolution: 24, 48 for the Grčar
machine, :func:`drive_core.pmsm_params.cogging_base_order`) and unknown ``p``. The estimate (20)
``t^_c = w^T p^`` is *subtracted* from the torque reference (the cogging torque drives the shaft
like the motor torque: ``J d omega_m/dt = t_e + t_c - ...``), so the speed deviation obeys (21)
``J d omega~/dt = -B omega~ + w^T (p - p^)``; the Lyapunov function (22)
``V = J omega~^2/2 + (p - p^)^T (p - p^)/(2 gamma)`` gives the update law (23)

.. math::

    \\frac{d\\hat p}{dt} = \\gamma\\,\\tilde\\omega_m\\,w(\\theta_m),\\qquad
    \\tilde\\omega_m = \\omega_m - \\omega^*

(the extract lost the signs; these make ``dV/dt = -B omega~^2 <= 0``). With the speed PI in
the loop the transfer from a torque disturbance to the speed error,
``s / (J s^2 + k_t K_pw s + k_t K_iw)``, is positive real, so the gradient law still converges;
its averaged rate for a pair at the frequency ``Omega = k omega_m`` is
``gamma Re G(j Omega) / 2`` (:meth:`CoggingCompensator.design`).

Speed-dependent weighting (the paper's ``Delta t^_c = t^_c exp f(|omega_m|)``): the
compensation torque is ``Delta t_c = -g t^_c`` with ``g = exp(-|omega_m| / omega_w)``, and
the same weight scales the adaptation rate, so the adaptation's loop gain falls as ``g^2``
with speed. Above the mechanical cut-off the inertia filters the cogging anyway, and there
the sampled speed measurement's phase lag at ``k omega_m`` would erode the positive-real
condition and the noise would drive the estimate; with the weighting the compensation fades
out instead (as ``g -> 0`` the estimate freezes and keeps its value). At a constant speed
with ``0 < g < 1`` the estimate can still settle at ``p/g`` (its weighted output cancels the
cogging), only slowly. ``omega_w = inf`` disables the weighting.

Plain floats, explicit state, :class:`~drive_core.errors.InputError` naming a bad input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.pmsm_params import EMFCoefficients

__all__ = ["FeedbackLinearisingTorqueControl", "FLTorqueOutput", "CoggingCompensator",
           "emf_flux_q", "emf_flux_d"]


def _number(where: str, name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: {name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{where}: {name} must be finite, got {value!r}")
    return v


def _param(where: str, name: str, value, rule: str = ">=0") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ParameterError(f"{where}.{name}: must be a number, got {value!r}")
    v = float(value)
    if rule == ">=0" and not (v >= 0.0 and math.isfinite(v)):
        raise ParameterError(f"{where}.{name}: must be finite and >= 0, got {value!r}")
    if rule == ">0" and not v > 0.0:
        raise ParameterError(f"{where}.{name}: must be > 0, got {value!r}")
    return v


def emf_flux_q(p: EMFCoefficients, theta_e: float) -> tuple[float, float]:
    """``(Psi_q(theta_e), dPsi_q/dtheta_e)`` [V s], [V s/rad] of the EMF flux (seed 003, eq. (4)/(10))."""
    s6, c6 = math.sin(6.0 * theta_e), math.cos(6.0 * theta_e)
    s12, c12 = 2.0 * s6 * c6, c6 * c6 - s6 * s6
    return (p.Psi_q0 + p.Psi_q6 * c6 + p.Psi_q12 * c12,
            -6.0 * p.Psi_q6 * s6 - 12.0 * p.Psi_q12 * s12)


def emf_flux_d(p: EMFCoefficients, theta_e: float) -> float:
    """``Psi_d(theta_e)`` [V s] of the EMF flux (seed 003, eq. (4)/(10))."""
    s6, c6 = math.sin(6.0 * theta_e), math.cos(6.0 * theta_e)
    return p.Psi_d6 * s6 + p.Psi_d12 * 2.0 * s6 * c6


@dataclass(frozen=True)
class FLTorqueOutput:
    """One period of the feedback-linearising law (at ``t_k``).

    Attributes
    ----------
    u_q : float
        q-axis voltage (17) [V] (before the converter's voltage limit).
    t_hat : float
        Estimated torque ``c Psi^_q(theta_e) i_q`` at ``t_k`` [N m] (eq. (13), measured current).
    e_te : float
        Torque error ``t_ref - t^_e`` [N m].
    v_q : float
        New input (18) [N m/s], the commanded ``dt^_e/dt``.
    i_q_ref : float
        The current that produces ``t_ref`` with the estimated flux, ``t_ref / (c Psi^_q)`` [A].
    Psi_q : float
        Estimated EMF flux at the mid-period angle [V s].
    """

    u_q: float
    t_hat: float
    e_te: float
    v_q: float
    i_q_ref: float
    Psi_q: float


class FeedbackLinearisingTorqueControl:
    """Feedback-linearising torque controller on the flux estimate, seed 003 eqs. (17)-(18).

    Parameters
    ----------
    p : int
        Pole pairs (``c = 3p/2``).
    L : float
        Model inductance ``L = L_q`` [H].
    k_pq : float
        Proportional gain of (18) [1/s] (torque time constant ``(1 + k_dq)/k_pq``).
    k_dq : float
        Derivative gain of (18) [-].
    Psi_min : float
        Floor of ``|Psi^_q|`` [V s] used in the division of (17) (a diverged estimate cannot
        make the gain explode).
    """

    _name = "pmsm_fl_torque"

    def __init__(self, p: int, L: float, k_pq: float = 2000.0, k_dq: float = 0.0, Psi_min: float = 1e-3):
        if isinstance(p, bool) or not isinstance(p, int) or p < 1:
            raise ParameterError(f"{self._name}.p: pole pairs must be an integer >= 1, got {p!r}")
        self.c = 1.5 * p
        self.L = _param(self._name, "L", L, ">0")
        self.k_pq = _param(self._name, "k_pq", k_pq)
        self.k_dq = _param(self._name, "k_dq", k_dq)
        self.Psi_min = _param(self._name, "Psi_min", Psi_min, ">0")
        self._t_ref_prev: float | None = None

    def reset(self) -> None:
        """Forget the previous torque reference (derivative term restarts)."""
        self._t_ref_prev = None

    def compute(self, t_ref: float, i_d: float, i_q: float, omega_e: float, theta_e: float,
                flux: EMFCoefficients, R: float, dt: float) -> FLTorqueOutput:
        """The q-axis voltage (17) for the period ``[t_k, t_k + dt]``.

        Parameters
        ----------
        t_ref : float
            Torque reference [N m].
        i_d, i_q : float
            Measured rotor-frame currents at ``t_k`` [A].
        omega_e, theta_e : float
            Electrical speed [rad/s] and angle [rad] at ``t_k``.
        flux : EMFCoefficients
            Estimated EMF-flux coefficients ``p^_Psi`` (eq. (10)) [V s].
        R : float
            Model resistance ``R^`` [ohm].
        dt : float
            Control period [s].
        """
        w = self._name
        t_ref = _number(w, "t_ref", t_ref)
        i_d = _number(w, "i_d", i_d)
        i_q = _number(w, "i_q", i_q)
        we = _number(w, "omega_e", omega_e)
        th = _number(w, "theta_e", theta_e)
        R = _number(w, "R", R)
        dt = _number(w, "dt", dt)
        if not dt > 0.0:
            raise InputError(f"{w}: dt must be > 0 s, got {dt!r}")
        if not isinstance(flux, EMFCoefficients):
            raise InputError(f"{w}: flux must be EMFCoefficients, got {type(flux).__name__}")
        for name, v in zip(("Psi_d6", "Psi_d12", "Psi_q0", "Psi_q6", "Psi_q12"), flux.as_tuple()):
            _number(w, f"flux.{name}", v)
        c, L = self.c, self.L
        Pq_k, _ = emf_flux_q(flux, th)
        t_hat = c * _floor(Pq_k, self.Psi_min) * i_q
        e = t_ref - t_hat
        dref = 0.0 if self._t_ref_prev is None else (t_ref - self._t_ref_prev) / dt
        self._t_ref_prev = t_ref
        v_q = (self.k_pq * e + self.k_dq * dref) / (1.0 + self.k_dq)
        Pq, dPq = emf_flux_q(flux, th + 0.5 * we * dt)
        Pq = _floor(Pq, self.Psi_min)
        u_q = R * i_q + we * L * i_d + we * Pq + L / (c * Pq) * (v_q - c * i_q * we * dPq)
        return FLTorqueOutput(u_q, t_hat, e, v_q, t_ref / (c * Pq), Pq)


def _floor(Pq: float, Psi_min: float) -> float:
    return Pq if abs(Pq) >= Psi_min else math.copysign(Psi_min, Pq if Pq else 1.0)


class CoggingCompensator:
    """Adaptive feed-forward cogging compensation, seed 003 eqs. (20)-(23) (module docstring).

    Parameters
    ----------
    orders : sequence of int
        Mechanical orders ``k`` of the compensated harmonics [per revolution], e.g. ``(24, 48)``.
    gamma : float
        Adaptation gain of (23) [N m/rad] (``p^`` in N m, the speed error in rad/s).
    omega_w : float
        Speed scale of the weighting ``g = exp(-|omega_m|/omega_w)`` [rad/s] (``inf``: none).
    p0 : sequence of float, optional
        Initial ``[a^_1, b^_1, a^_2, b^_2, ...]`` [N m] (default zeros).
    """

    _name = "cogging_compensator"

    def __init__(self, orders=(24, 48), gamma: float = 1.0, omega_w: float = math.inf, p0=None):
        try:
            orders = tuple(orders)
        except TypeError:
            raise ParameterError(f"{self._name}.orders: a sequence of integers, got {orders!r}") from None
        if not orders or not all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in orders):
            raise ParameterError(f"{self._name}.orders: positive integers per revolution, got {orders!r}")
        self.orders = orders
        self.gamma = _param(self._name, "gamma", gamma)
        if isinstance(omega_w, bool) or not isinstance(omega_w, (int, float)) or not omega_w > 0:
            raise ParameterError(f"{self._name}.omega_w: must be > 0 rad/s (inf: no weighting), got {omega_w!r}")
        self.omega_w = float(omega_w)
        n = 2 * len(orders)
        if p0 is None:
            self.p_hat = [0.0] * n
        else:
            p0 = list(p0)
            if len(p0) != n or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in p0):
                raise ParameterError(f"{self._name}.p0: {n} finite numbers [N m], got {p0!r}")
            self.p_hat = [float(v) for v in p0]

    @classmethod
    def design(cls, J: float, k_t_Kp_w: float, k_t_Ki_w: float, omega_m: float, tau: float,
               orders=(24, 48), **kw) -> "CoggingCompensator":
        """``gamma`` for an averaged time constant ``tau`` [s] of the *first* order's pair at the
        speed ``omega_m`` [rad/s], from the speed-error response to a torque disturbance with
        the speed PI in the loop, ``G(s) = s / (J s^2 + k_t K_pw s + k_t K_iw)`` [rad/(N m s)]
        (``J`` [kg m^2], ``k_t K_pw`` [N m s/rad], ``k_t K_iw`` [N m/rad]):
        ``gamma = 2 / (tau Re G(j k_1 omega_m))``."""
        for name, v in (("J", J), ("omega_m", omega_m), ("tau", tau)):
            _param(cls._name, name, v, ">0")
        Om = tuple(orders)[0] * omega_m
        G = 1j * Om / (J * (1j * Om) ** 2 + k_t_Kp_w * 1j * Om + k_t_Ki_w)
        if not G.real > 0:
            raise ParameterError(f"{cls._name}.design: Re G(j Omega) = {G.real!r} is not > 0")
        return cls(orders=orders, gamma=2.0 / (tau * G.real), **kw)

    def weight(self, omega_m: float) -> float:
        """``g = exp(-|omega_m| / omega_w)`` [-] (the paper's ``exp f(|omega_m|)``)."""
        return math.exp(-abs(omega_m) / self.omega_w) if math.isfinite(self.omega_w) else 1.0

    def cogging_estimate(self, theta_m: float) -> float:
        """``t^_c(theta_m) = w^T p^`` [N m] (eq. (20))."""
        th = _number(self._name, "theta_m", theta_m)
        p = self.p_hat
        return sum(p[2 * j] * math.cos(k * th) + p[2 * j + 1] * math.sin(k * th)
                   for j, k in enumerate(self.orders))

    def compensation(self, theta_m: float, omega_m: float) -> float:
        """Torque to add to the torque reference, ``Delta t_c = -g(omega_m) t^_c(theta_m)`` [N m]."""
        return -self.weight(_number(self._name, "omega_m", omega_m)) * self.cogging_estimate(theta_m)

    def update(self, dt: float, omega_err: float, theta_m: float, omega_m: float) -> None:
        """Advance (23) over ``dt`` [s] (forward Euler) with the speed error
        ``omega_err = omega_m - omega*`` [rad/s] at ``theta_m`` [rad]; rate scaled by ``g(omega_m)``."""
        w = self._name
        dt = _number(w, "dt", dt)
        e = _number(w, "omega_err", omega_err)
        th = _number(w, "theta_m", theta_m)
        g = self.weight(_number(w, "omega_m", omega_m))
        a = dt * self.gamma * g * e
        p = self.p_hat
        for j, k in enumerate(self.orders):
            p[2 * j] += a * math.cos(k * th)
            p[2 * j + 1] += a * math.sin(k * th)
