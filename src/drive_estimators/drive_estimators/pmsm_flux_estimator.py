"""Adaptive flux/torque and resistance estimators for the PMSM (seed 003, eqs. (5)-(13), (26)).

Signs restored (the extract lost them) for the plant convention of
:mod:`drive_plant.pmsm`: ``e_dq = omega_e Psi_dq`` is a voltage *drop*, so

.. math::

    \\frac{d}{dt} i = A i - \\omega_e F i + D \\Psi + L^{-1} u,\\quad
    A = \\mathrm{diag}(-R/L, -R/L),\\ F = \\begin{bmatrix}0 & -1\\\\ 1 & 0\\end{bmatrix},\\
    D = \\mathrm{diag}(-\\omega_e/L, -\\omega_e/L)

(``-omega_e F i = (omega_e i_q, -omega_e i_d)``, the rotational cross terms of eq. (2)).

**Total-flux estimator (5)-(9)** (:class:`TotalFluxEstimator`): current model
``d i^/dt = A i^ - omega_e F i^ + D Psi^ + L^-1 u + K (i - i^)``, ``K = diag(k_d, k_q)``,
error ``e_i = i - i^``: ``de_i/dt = (A - omega_e F - K) e_i + D e_Psi``. With
``V = e_i^T P e_i + delta e_Psi^T e_Psi`` and ``dPsi/dt ~ 0`` the adaptation law (9) is
``dPsi^/dt = (1/delta) D^T P e_i``. Because ``F`` is skew-symmetric,
``(A - omega_e F - K)^T + (A - omega_e F - K) = 2 (A - K)`` is negative definite for every
``omega_e``: ``P = I`` solves the Lyapunov equation (``Q = 2 (R/L + K)``), so
``dPsi^/dt = -gamma (omega_e / L) e_i`` with ``gamma = 1/delta``. Linearised per axis,
``Psi^/Psi = b / (s^2 + a s + b)``, ``a = R/L + k``, ``b = gamma omega_e^2 / L^2``: a low-pass
whose lag at ``6 omega_e, 12 omega_e`` is the paper's "phase lag reduces the accuracy at higher
motor speed". :meth:`TotalFluxEstimator.design` picks ``k, gamma`` for a natural frequency.

**Fourier-coefficient estimator (10)-(13)** (:class:`FourierFluxEstimator`):
``Psi(theta_e) = psi(theta_e) p_Psi`` with ``p_Psi = [Psi_d6, Psi_d12, Psi_q0, Psi_q6, Psi_q12]``
and the regressor
``psi = [[sin 6t, sin 12t, 0, 0, 0], [0, 0, 1, cos 6t, cos 12t]]``; ``V = e_i^T P e_i + delta
e_p^T e_p`` gives (12) ``dp^/dt = gamma psi^T D^T P e_i``. Averaged (``e_i`` as a first-order
response to ``D psi e_p``), coefficient ``j`` of order ``n`` converges with the rate
``gamma omega_e^2 c_j a / (L^2 (a^2 + n^2 omega_e^2))``, ``c_j = 1`` (``Psi_q0``) or ``1/2``;
:meth:`FourierFluxEstimator.design` sets ``gamma`` for a time constant of the slowest (12th).
Torque (13): ``t_e^ = c (Psi^_d i^_d + Psi^_q i^_q)``, ``c = 3p/2`` (eq. (13) at ``i_d = 0``).

**Resistance estimator (26)** (:class:`ResistanceEstimator`), d axis:
``d i^_d/dt = -(R^/L) i^_d + (u_d + omega_e L i_q - omega_e Psi_d)/L + k_i e_d``,
``dR^/dt = -k_R i^_d e_d``, ``e_d = i_d - i^_d``, ``R^(0) = R_nominal``. From
``V = e_d^2/2 + (R - R^)^2/(2 L k_R)``: ``dV/dt = -(R/L + k_i) e_d^2 <= 0``. It needs d-axis
excitation (``i_d != 0``; the paper used the d-axis voltage and current): with ``i_d = 0``
``R`` is not observable from the d axis and ``R^`` stays put.

Discrete implementation (all three): inputs of one call are the samples at ``t_k`` (currents,
``omega_e``, ``theta_e``) and the voltage held over ``[t_k, t_k + dt]`` (the converter's average).
The model error ``e = i_k - i^(t_k)`` is formed at the sample and held over the period; the
model and the adaptation are integrated over the period by RK4 substeps with ``theta_e``
advancing as ``theta_e,k + omega_e s``. At the true parameters the model reproduces the plant's
sampled current, so the fixed point is unbiased. The estimate returned belongs to ``t_k``.

Sampled-data gradient (Fourier estimator): the adaptation (12) pairs the held error ``e_k``
with the regressor at the *same* instant, ``psi(theta_e,k)``, held over the period too (the
model's EMF term still turns with ``theta_e``). Pairing the held error with the turning
regressor ``psi(theta_e,k + omega_e s)`` adds a half-period lag ``n omega_e dt/2`` to the
error model's own phase ``-atan(n omega_e / a)`` (``a = R/L + k``); at 200 rad/s (n = 12,
``omega_e`` = 800 rad/s, 10 kHz) that is -27 deg on top of -83 deg, past -90 deg, and the
12th-harmonic coefficients diverged (docs/pmsm.md, experiment 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.machines import PMSMParams
from drive_core.pmsm_params import EMFCoefficients

__all__ = ["FluxEstimate", "TotalFluxEstimator", "FourierFluxEstimator", "ResistanceEstimator",
           "FluxAndResistanceEstimator"]


@dataclass(frozen=True)
class FluxEstimate:
    """Estimator output at the instant of its inputs ``t_k``.

    Attributes
    ----------
    Psi_d, Psi_q : float
        Estimated EMF flux at ``theta_e,k`` [V s].
    i_d_hat, i_q_hat : float
        Model currents at ``t_k`` [A].
    t_e : float
        Estimated torque (13) from the model currents [N m].
    t_e_meas : float
        Same with the measured currents [N m].
    coefficients : EMFCoefficients or None
        Fourier coefficients (eq. (10)) for :class:`FourierFluxEstimator`.
    R : float
        Resistance used by the model [ohm].
    """

    Psi_d: float
    Psi_q: float
    i_d_hat: float
    i_q_hat: float
    t_e: float
    t_e_meas: float
    coefficients: EMFCoefficients | None
    R: float


def _finite(where, **values):
    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{where}: {name} must be a finite number, got {v!r}")


def _pair(where, name, v):
    try:
        a, b = v
    except (TypeError, ValueError):
        raise InputError(f"{where}: {name} must be a pair (d, q), got {v!r}") from None
    _finite(where, **{f"{name}[0]": a, f"{name}[1]": b})
    return float(a), float(b)


def _substeps(dt, omega_e, a):
    return max(1, math.ceil(max(12.0 * abs(omega_e), a) * dt / 0.2))


class _CurrentModelBase:
    """Shared: nominal model, gains, current model state, input checks."""

    _name = "pmsm estimator"

    def __init__(self, params: PMSMParams, k_d: float, k_q: float, gamma: float, R: float | None,
                 L: float | None):
        if not isinstance(params, PMSMParams):
            raise ParameterError(f"{self._name}: expected PMSMParams, got {type(params).__name__}")
        for name, v in (("k_d", k_d), ("k_q", k_q), ("gamma", gamma)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ParameterError(f"{self._name}: {name} must be a finite number >= 0, got {v!r}")
        self.params = params
        self.k_d, self.k_q, self.gamma = float(k_d), float(k_q), float(gamma)
        self.L = 0.5 * (params.Ld + params.Lq) if L is None else float(L)
        if not self.L > 0.0:
            raise ParameterError(f"{self._name}: L must be > 0 H, got {L!r}")
        self.R = params.R if R is None else float(R)
        self.c = 1.5 * params.p
        self.i_d_hat = self.i_q_hat = 0.0

    def set_resistance(self, R: float) -> None:
        """Resistance of the current model [ohm] (e.g. from :class:`ResistanceEstimator`)."""
        _finite(self._name, R=R)
        if not R > 0.0:
            raise InputError(f"{self._name}: R must be > 0 ohm, got {R!r}")
        self.R = float(R)

    def _inputs(self, dt, u_dq, i_dq, omega_e, theta_e):
        w = f"{self._name}.step"
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise InputError(f"{w}: dt must be finite and > 0 s, got {dt!r}")
        ud, uq = _pair(w, "u_dq", u_dq)
        i_d, i_q = _pair(w, "i_dq", i_dq)
        _finite(w, omega_e=omega_e, theta_e=theta_e)
        return float(dt), ud, uq, i_d, i_q, float(omega_e), float(theta_e)


class TotalFluxEstimator(_CurrentModelBase):
    """Lyapunov-based adaptive estimator of the total EMF flux ``Psi = (Psi_d, Psi_q)`` (5)-(9).

    Parameters
    ----------
    params : PMSMParams
        Nominal model (``R``, ``Ld``, ``Lq``, ``p``; ``psi_pm`` for the initial ``Psi_q``).
    k_d, k_q : float
        Current-model correction gains ``K`` [1/s].
    gamma : float
        Adaptation gain ``1/delta`` [-] (``P = I``).
    R, L : float, optional
        Model resistance/inductance overriding ``params`` [ohm], [H].
    Psi0 : tuple, optional
        Initial ``(Psi_d, Psi_q)`` [V s] (default ``(0, psi_pm)``).
    """

    _name = "total_flux_estimator"

    def __init__(self, params: PMSMParams, *, k_d: float = 2000.0, k_q: float = 2000.0,
                 gamma: float = 0.01, R: float | None = None, L: float | None = None,
                 Psi0: tuple[float, float] | None = None):
        super().__init__(params, k_d, k_q, gamma, R, L)
        self.Psi_d, self.Psi_q = (0.0, params.psi_pm) if Psi0 is None else map(float, Psi0)

    @classmethod
    def design(cls, params: PMSMParams, omega_e: float, omega_n: float, zeta: float = 0.7,
               **kw) -> "TotalFluxEstimator":
        """Gains for a per-axis natural frequency ``omega_n`` [rad/s] and damping ``zeta`` at
        the electrical speed ``omega_e`` [rad/s]: ``k = 2 zeta omega_n - R/L``,
        ``gamma = (omega_n L / omega_e)^2``."""
        if not omega_e or not omega_n > 0.0:
            raise ParameterError("total_flux_estimator.design: omega_e != 0 and omega_n > 0 needed")
        L = 0.5 * (params.Ld + params.Lq)
        k = max(0.0, 2.0 * zeta * omega_n - params.R / L)
        return cls(params, k_d=k, k_q=k, gamma=(omega_n * L / omega_e) ** 2, **kw)

    def _rhs(self, x, ud, uq, ed, eq, we, th):
        idh, iqh, Pd, Pq = x
        iL = 1.0 / self.L
        a = self.R * iL
        did = -a * idh + we * iqh - we * iL * Pd + ud * iL + self.k_d * ed
        diq = -a * iqh - we * idh - we * iL * Pq + uq * iL + self.k_q * eq
        g = -self.gamma * we * iL
        return (did, diq, g * ed, g * eq)

    def step(self, dt: float, u_dq, i_dq, omega_e: float, theta_e: float) -> FluxEstimate:
        """One sample: currents, ``omega_e`` [rad/s], ``theta_e`` [rad] at ``t_k``; ``u_dq`` [V]
        held over ``dt`` [s]. Returns the estimate at ``t_k`` and advances to ``t_k + dt``."""
        dt, ud, uq, i_d, i_q, we, th = self._inputs(dt, u_dq, i_dq, omega_e, theta_e)
        ed, eq = i_d - self.i_d_hat, i_q - self.i_q_hat
        out = FluxEstimate(self.Psi_d, self.Psi_q, self.i_d_hat, self.i_q_hat,
                           self.c * (self.Psi_d * self.i_d_hat + self.Psi_q * self.i_q_hat),
                           self.c * (self.Psi_d * i_d + self.Psi_q * i_q), None, self.R)
        x = (self.i_d_hat, self.i_q_hat, self.Psi_d, self.Psi_q)
        x = _rk4(self._rhs, x, dt, _substeps(dt, we, self.R / self.L + max(self.k_d, self.k_q)),
                 (ud, uq, ed, eq, we), th, we)
        self.i_d_hat, self.i_q_hat, self.Psi_d, self.Psi_q = x
        return out


class FourierFluxEstimator(_CurrentModelBase):
    """Adaptive estimator of the flux Fourier coefficients ``p_Psi`` (eqs. (10)-(13)).

    Parameters
    ----------
    params : PMSMParams
        Nominal model.
    k_d, k_q : float
        Current-model correction gains [1/s].
    gamma : float
        Adaptation gain ``1/delta`` [-] (see :meth:`design`).
    R, L : float, optional
        Model resistance/inductance overriding ``params``.
    p0 : sequence of 5 floats, optional
        Initial ``[Psi_d6, Psi_d12, Psi_q0, Psi_q6, Psi_q12]`` (default ``[0, 0, psi_pm, 0, 0]``).
    """

    _name = "fourier_flux_estimator"

    def __init__(self, params: PMSMParams, *, k_d: float = 1000.0, k_q: float = 1000.0,
                 gamma: float = 1.0e-5, R: float | None = None, L: float | None = None,
                 p0=None):
        super().__init__(params, k_d, k_q, gamma, R, L)
        p0 = (0.0, 0.0, params.psi_pm, 0.0, 0.0) if p0 is None else tuple(map(float, p0))
        if len(p0) != 5:
            raise ParameterError(f"{self._name}: p0 must have 5 entries, got {len(p0)}")
        self.p_hat = p0

    @classmethod
    def design(cls, params: PMSMParams, omega_e: float, tau: float = 0.1, k: float = 1000.0,
               **kw) -> "FourierFluxEstimator":
        """``gamma`` for time constant ``tau`` [s] of the 12th-harmonic coefficients at
        electrical speed ``omega_e`` [rad/s] (averaged analysis, module docstring):
        ``gamma = 2 L^2 (a^2 + 144 omega_e^2) / (tau omega_e^2 a)``, ``a = R/L + k``."""
        if not omega_e or not tau > 0.0:
            raise ParameterError("fourier_flux_estimator.design: omega_e != 0 and tau > 0 needed")
        L = 0.5 * (params.Ld + params.Lq)
        a = params.R / L + k
        gamma = 2.0 * L * L * (a * a + 144.0 * omega_e * omega_e) / (tau * omega_e * omega_e * a)
        return cls(params, k_d=k, k_q=k, gamma=gamma, **kw)

    @property
    def coefficients(self) -> EMFCoefficients:
        return EMFCoefficients(*self.p_hat)

    def emf_flux(self, theta_e: float) -> tuple[float, float]:
        """``Psi^(theta_e) = psi(theta_e) p^`` [V s] (eq. (10))."""
        p = self.p_hat
        s6, c6 = math.sin(6.0 * theta_e), math.cos(6.0 * theta_e)
        s12, c12 = 2.0 * s6 * c6, c6 * c6 - s6 * s6
        return (p[0] * s6 + p[1] * s12, p[2] + p[3] * c6 + p[4] * c12)

    def _rhs(self, x, ud, uq, ed, eq, we, rates, th):
        idh, iqh, p0, p1, p2, p3, p4 = x
        s6, c6 = math.sin(6.0 * th), math.cos(6.0 * th)
        s12, c12 = 2.0 * s6 * c6, c6 * c6 - s6 * s6
        Pd = p0 * s6 + p1 * s12
        Pq = p2 + p3 * c6 + p4 * c12
        iL = 1.0 / self.L
        a = self.R * iL
        did = -a * idh + we * iqh - we * iL * Pd + ud * iL + self.k_d * ed
        diq = -a * iqh - we * idh - we * iL * Pq + uq * iL + self.k_q * eq
        return (did, diq) + rates

    def _rates(self, ed, eq, we, th_k):
        """Adaptation (12) over the period: held error with the regressor at ``theta_e,k``
        (module docstring, sampled-data gradient)."""
        s6, c6 = math.sin(6.0 * th_k), math.cos(6.0 * th_k)
        s12, c12 = 2.0 * s6 * c6, c6 * c6 - s6 * s6
        iL = 1.0 / self.L
        gd = -self.gamma * we * iL * ed
        gq = -self.gamma * we * iL * eq
        return (gd * s6, gd * s12, gq, gq * c6, gq * c12)

    def step(self, dt: float, u_dq, i_dq, omega_e: float, theta_e: float) -> FluxEstimate:
        """As :meth:`TotalFluxEstimator.step`; the estimate carries the coefficients."""
        dt, ud, uq, i_d, i_q, we, th = self._inputs(dt, u_dq, i_dq, omega_e, theta_e)
        ed, eq = i_d - self.i_d_hat, i_q - self.i_q_hat
        Pd, Pq = self.emf_flux(th)
        out = FluxEstimate(Pd, Pq, self.i_d_hat, self.i_q_hat,
                           self.c * (Pd * self.i_d_hat + Pq * self.i_q_hat),
                           self.c * (Pd * i_d + Pq * i_q), self.coefficients, self.R)
        x = (self.i_d_hat, self.i_q_hat) + tuple(self.p_hat)
        x = _rk4(self._rhs, x, dt, _substeps(dt, we, self.R / self.L + max(self.k_d, self.k_q)),
                 (ud, uq, ed, eq, we, self._rates(ed, eq, we, th)), th, we)
        self.i_d_hat, self.i_q_hat = x[0], x[1]
        self.p_hat = tuple(x[2:])
        return out


class ResistanceEstimator:
    """Online stator-resistance estimator from the d axis (eq. (26)).

    Parameters
    ----------
    params : PMSMParams
        Nominal model; ``R^(0) = params.R`` unless ``R0`` is given.
    k_R : float
        Adaptation gain [ohm/(A^2 s)]; the averaged time constant is
        ``tau_R = (R + L k_i) / (k_R i_d^2)``.
    k_i : float
        Current-model correction gain [1/s] (0 = the paper's open model).
    R0, L : float, optional
        Initial resistance [ohm], model inductance [H].
    """

    _name = "resistance_estimator"

    def __init__(self, params: PMSMParams, *, k_R: float = 0.5, k_i: float = 0.0,
                 R0: float | None = None, L: float | None = None):
        if not isinstance(params, PMSMParams):
            raise ParameterError(f"{self._name}: expected PMSMParams, got {type(params).__name__}")
        for name, v in (("k_R", k_R), ("k_i", k_i)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ParameterError(f"{self._name}: {name} must be a finite number >= 0, got {v!r}")
        self.params = params
        self.k_R, self.k_i = float(k_R), float(k_i)
        self.L = 0.5 * (params.Ld + params.Lq) if L is None else float(L)
        self.R_hat = params.R if R0 is None else float(R0)
        self.i_d_hat = 0.0

    def step(self, dt: float, u_dq, i_dq, omega_e: float, theta_e: float,
             Psi_d6: float = 0.0, Psi_d12: float = 0.0) -> float:
        """One sample (as the flux estimators); ``Psi_d6, Psi_d12`` [V s] the d-axis EMF-flux
        harmonics (e.g. from :class:`FourierFluxEstimator`). Returns ``R^`` at ``t_k`` [ohm]."""
        w = f"{self._name}.step"
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise InputError(f"{w}: dt must be finite and > 0 s, got {dt!r}")
        ud, _ = _pair(w, "u_dq", u_dq)
        i_d, i_q = _pair(w, "i_dq", i_dq)
        _finite(w, omega_e=omega_e, theta_e=theta_e, Psi_d6=Psi_d6, Psi_d12=Psi_d12)
        out = self.R_hat
        ed = i_d - self.i_d_hat
        iL = 1.0 / self.L
        L = self.L
        kR, ki = self.k_R, self.k_i

        def rhs(x, we, th):
            idh, Rh = x
            Pd = Psi_d6 * math.sin(6.0 * th) + Psi_d12 * math.sin(12.0 * th)
            did = (-Rh * idh + ud + we * L * i_q - we * Pd) * iL + ki * ed
            return (did, -kR * idh * ed)

        x = _rk4(lambda x, we, th: rhs(x, we, th), (self.i_d_hat, self.R_hat), dt,
                 _substeps(dt, omega_e, self.R_hat * iL + ki), (), float(theta_e), float(omega_e),
                 plain=True)
        self.i_d_hat, self.R_hat = x
        return out


class FluxAndResistanceEstimator:
    """:class:`FourierFluxEstimator` with its resistance from :class:`ResistanceEstimator`
    (and the R estimator's d-axis flux harmonics from the Fourier estimate), as in the
    paper's experiments ("ohmic resistance ... estimated on line")."""

    def __init__(self, flux: FourierFluxEstimator, resistance: ResistanceEstimator):
        self.flux = flux
        self.resistance = resistance

    def step(self, dt: float, u_dq, i_dq, omega_e: float, theta_e: float) -> FluxEstimate:
        p = self.flux.p_hat
        R = self.resistance.step(dt, u_dq, i_dq, omega_e, theta_e, p[0], p[1])
        self.flux.set_resistance(max(R, 1e-6))
        return self.flux.step(dt, u_dq, i_dq, omega_e, theta_e)


def _rk4(rhs, x, dt, n, args, th0, we, plain=False):
    """RK4 over ``dt`` in ``n`` substeps; ``theta_e = th0 + we s`` within the period."""
    h = dt / n
    half = 0.5 * h
    h6 = h / 6.0
    s = 0.0
    for _ in range(n):
        th1, th2, th3 = th0 + we * s, th0 + we * (s + half), th0 + we * (s + h)
        if plain:
            k1 = rhs(x, we, th1)
            k2 = rhs([a + half * b for a, b in zip(x, k1)], we, th2)
            k3 = rhs([a + half * b for a, b in zip(x, k2)], we, th2)
            k4 = rhs([a + h * b for a, b in zip(x, k3)], we, th3)
        else:
            k1 = rhs(x, *args, th1)
            k2 = rhs([a + half * b for a, b in zip(x, k1)], *args, th2)
            k3 = rhs([a + half * b for a, b in zip(x, k2)], *args, th2)
            k4 = rhs([a + h * b for a, b in zip(x, k3)], *args, th3)
        x = tuple(a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
        s += h
    return x
