"""Online identification of the armature inductance L and the EMF constant K_e of a brushless
(surface PM synchronous) motor: seed 001 (Ohnishi, Matsui, Hori 1997) §9.2.1, the STR-based
identifier, eq. (9.4) / Fig. 9-2, and the MRAS-based identifier, eqs. (9.5)-(9.9) / Fig. 9-4.

The OCR text of the seed lost most of (9.4)-(9.9) (signs, indices, the matrix of (9.9)).
What survives: (9.4) is the *reference model*, the d-q voltage equation of the motor solved
for the sampled current ``i(n-1)`` from ``i(n-2)``, ``v(n-2)``, ``omega_r(n-2)`` and the
estimates ``L(n-2)``, ``K_e(n-2)``; (9.5) is the current difference model - motor, which
(9.6) splits into a d-axis part proportional to ``1/L - 1/L^`` with the regressor
``T (v_d - R i_d)`` and (9.7) a q-axis part proportional to ``K_e - K^_e`` with the regressor
``omega_r T / L`` once L is identified; (9.8) updates ``[1/L^, K^_e]`` by a
proportional-plus-sum law on ``sgn[A] Delta i`` with gain matrices ``K_P``, ``K_I``, and
(9.9) defines ``A = diag(T (v_d - R i_d), omega_r T / L)``. Reconstructed here with
standard dq theory (rotor frame, amplitude-invariant, ``L = L_d = L_q``):

.. math::

    L \\dot i_d = v_d - R i_d + \\omega_e L i_q, \\qquad
    L \\dot i_q = v_q - R i_q - \\omega_e L i_d - \\omega_e K_e

integrated over one sampling period ``T`` with the voltage held (its period mean) and the
currents taken linear between their samples (trapezoidal rule; the seed's forward form
with the values of ``n-2`` leaves an error of order ``omega_e T`` in the rotation terms,
0.13 rad per period at the rig's rated speed):

.. math::

    y_d &= \\Delta i_d - \\omega_e T \\bar i_q = a_d \\theta_1, \\\\
    y_q &= \\Delta i_q + \\omega_e T \\bar i_d = a_q \\theta_1 - \\omega_e T \\theta_2, \\qquad
    a_{d,q} = T (\\bar v_{d,q} - R \\bar i_{d,q}),\\quad
    \\theta_1 = 1/L,\\ \\theta_2 = K_e / L

(:func:`period_regression`; ``Delta i = i(n) - i(n-1)``, bars are period means). In steady
state with ``i_d = 0`` this is ``v_d = -omega_e L i_q`` and ``v_q = R i_q + omega_e K_e``:
L is seen through the d axis and needs load *and* speed, K_e through the q axis and needs
speed, and a resistance error biases it by ``-Delta R i_q / omega_e`` (the seed's larger K_e
error at low speed, Fig. 9-5).

* :class:`STRIdentifier` (9.4): the identifier of a self-tuning regulator, recursive least
  squares with exponential forgetting (the estimate that makes the model's output error as
  small as possible in the least-squares sense; the seed gives no update formula), in the
  seed's decomposition: ``1/L`` from the d axis, then ``K_e`` from the q axis with that L.
* :class:`MRASIdentifier` (9.5)-(9.9): the model (9.4) with the present estimates predicts
  the current; its error ``Delta i_d = a_d (1/L - 1/L^)`` (9.6) adapts ``1/L^``, then, with
  the updated ``L^`` ("under the assumption that L could be identified", 9.7),
  ``Delta i_q = -(omega_e T / L^) (K_e - K^_e)`` adapts ``K^_e``, each by (9.8):
  ``x^(n) = x_I(n) + K_P sgn(A) Delta i``, ``x_I(n) = x_I(n-1) + K_I sgn(A) Delta i``
  (a sign-regressor PI law: no multiplication by the regressor, the seed's "simple
  algorithm" for the controller CPU). ``x_I`` starts at the initial estimates.

Both are pure (plain floats), one :meth:`step` per control period from the samples at its
two ends, the period's mean rotor-frame voltage and the electrical speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.machines import PMSMParams

__all__ = ["PeriodRegression", "period_regression", "STRIdentifier", "MRASIdentifier"]


def _num(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"brushless identifier: {name} must be a finite number, got {v!r}")
    return float(v)


def _positive(where: str, name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{where}: {name} must be a finite number > 0, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class PeriodRegression:
    """One period of the model (9.4): ``y_d = a_d theta_1``, ``y_q = a_q theta_1 - w theta_2``.

    Attributes
    ----------
    y_d, y_q : float
        Current increments less the rotation terms [A].
    a_d, a_q : float
        ``T (v - R i)`` of the period [V s].
    w : float
        ``omega_e T`` [rad].
    """

    y_d: float
    y_q: float
    a_d: float
    a_q: float
    w: float


def period_regression(dt: float, i_prev: tuple, i_now: tuple, u_dq: tuple, omega_e: float,
                      R: float) -> PeriodRegression:
    """The regression of seed 001 eq. (9.4) over one period (module docstring).

    Parameters
    ----------
    dt : float
        Sampling period ``T`` [s].
    i_prev, i_now : (float, float)
        ``(i_d, i_q)`` sampled at the start and at the end of the period [A] (each in the
        rotor frame at its own angle).
    u_dq : (float, float)
        Mean rotor-frame voltage over the period [V].
    omega_e : float
        Electrical speed [rad/s].
    R : float
        Armature resistance the model uses [ohm].
    """
    id0, iq0 = _num("i_d", i_prev[0]), _num("i_q", i_prev[1])
    id1, iq1 = _num("i_d", i_now[0]), _num("i_q", i_now[1])
    ud, uq = _num("u_d", u_dq[0]), _num("u_q", u_dq[1])
    w = _num("omega_e", omega_e) * dt
    idm, iqm = 0.5 * (id0 + id1), 0.5 * (iq0 + iq1)
    return PeriodRegression(y_d=id1 - id0 - w * iqm, y_q=iq1 - iq0 + w * idm,
                            a_d=dt * (ud - R * idm), a_q=dt * (uq - R * iqm), w=w)


class _Identifier:
    """Common state: the model's resistance, the sampling period, the nominal start."""

    where = "identifier"

    def __init__(self, params: PMSMParams, dt: float, L0: float | None, Ke0: float | None):
        if not isinstance(params, PMSMParams):
            raise ParameterError(f"{self.where}: expected PMSMParams, got {type(params).__name__}")
        self.params = params
        self.dt = _positive(self.where, "dt", dt)
        self.R = params.R
        self.L0 = _positive(self.where, "L0", params.Lq if L0 is None else L0)
        self.Ke0 = _positive(self.where, "Ke0", params.psi_pm if Ke0 is None else Ke0)
        self.error = (0.0, 0.0)     # the period's (Delta i_d, Delta i_q) prediction error [A]

    def set_resistance(self, R: float) -> None:
        """The model's armature resistance from now on [ohm] (e.g. from the winding temperature)."""
        self.R = _positive(self.where, "R", R)

    def step(self, i_prev, i_now, u_dq, omega_e) -> tuple[float, float]:
        """Advance over one period; returns ``(L^ [H], K^_e [V s])``.

        Parameters
        ----------
        i_prev, i_now : (float, float)
            ``(i_d, i_q)`` at the start and end of the period [A].
        u_dq : (float, float)
            Mean rotor-frame voltage over the period [V].
        omega_e : float
            Electrical speed over the period [rad/s].
        """
        return self.update(period_regression(self.dt, i_prev, i_now, u_dq, omega_e, self.R))

    def update(self, r: PeriodRegression) -> tuple[float, float]:
        raise NotImplementedError


class STRIdentifier(_Identifier):
    """STR-based identifier of L and K_e, seed 001 eq. (9.4) (module docstring).

    Recursive least squares with exponential forgetting ``lambda = 1 - T / memory`` in the
    seed's decomposition (9.6)-(9.7): ``theta_1 = 1/L`` from the d-axis equation
    ``y_d = a_d theta_1``, then, with the updated ``theta_1``, ``K_e`` from the q-axis
    equation rearranged as ``a_q - y_q / theta_1 = omega_e T K_e``. Two scalar estimators
    rather than one two-parameter one: the q-axis equation is a hundred times better excited
    than the d-axis one, and a joint least-squares fit would let the q axis's unmodelled EMF
    ripple (the flux harmonics) leak into ``1/L``. Each covariance is bounded by its initial
    value (no wind-up while its axis is not excited, e.g. L at no load).

    Parameters
    ----------
    params : PMSMParams
        Nominal machine (``R`` for the model, ``Lq``, ``psi_pm`` for the start).
    dt : float
        Sampling period [s].
    memory : float
        Time constant of the forgetting [s] (``> dt``).
    L0, Ke0 : float, optional
        Initial estimates [H], [V s] (default: the nominal ``Lq``, ``psi_pm``).
    rel_spread : float
        Initial standard deviation of each parameter relative to its start [-] (``P(0)``).
    bound : float
        The covariance is bounded by ``bound * P(0)`` (anti-windup; ``>= 1``).
    """

    where = "str identifier"

    def __init__(self, params: PMSMParams, dt: float, memory: float = 0.1, L0: float | None = None,
                 Ke0: float | None = None, rel_spread: float = 100.0, bound: float = 1.0):
        super().__init__(params, dt, L0, Ke0)
        bound = _positive(self.where, "bound", bound)
        if bound < 1.0:
            raise ParameterError(f"{self.where}: bound must be >= 1, got {bound!r}")
        memory = _positive(self.where, "memory", memory)
        if memory <= self.dt:
            raise ParameterError(f"{self.where}: memory must exceed dt ({self.dt!r} s), got {memory!r}")
        rel_spread = _positive(self.where, "rel_spread", rel_spread)
        self.lam = 1.0 - self.dt / memory
        self.theta_1 = 1.0 / self.L0        # 1/L^ [1/H]
        self.Ke_hat = self.Ke0              # K^_e [V s]
        self._P0 = ((rel_spread * self.theta_1) ** 2, (rel_spread * self.Ke_hat) ** 2)
        self.P = list(self._P0)
        self._P_max = (bound * self._P0[0], bound * self._P0[1])

    @property
    def L(self) -> float:
        """Estimated inductance ``1/theta_1`` [H]."""
        return 1.0 / self.theta_1

    @property
    def Ke(self) -> float:
        """Estimated EMF constant [V s] (in SI units also the torque constant / (3/2 p))."""
        return self.Ke_hat

    def _rls(self, j: int, x: float, phi: float, y: float) -> tuple[float, float]:
        """One scalar RLS step of parameter ``j``: ``y = phi x``; returns (new x, prior error)."""
        P = min(self.P[j] / self.lam, self._P_max[j])
        e = y - phi * x
        k = P * phi / (1.0 + phi * phi * P)
        self.P[j] = P - k * phi * P
        return x + k * e, e

    def update(self, r: PeriodRegression) -> tuple[float, float]:
        th1, e_d = self._rls(0, self.theta_1, r.a_d, r.y_d)
        if th1 > 0:
            self.theta_1 = th1
        else:   # a non-physical 1/L (excitation lost under noise): keep the last and restart P
            self.P[0] = self._P0[0]
        e_q = r.y_q - (r.a_q - r.w * self.Ke_hat) * self.theta_1
        self.Ke_hat, _ = self._rls(1, self.Ke_hat, r.w, r.a_q - r.y_q / self.theta_1)
        self.error = (e_d, e_q)
        return self.L, self.Ke


class MRASIdentifier(_Identifier):
    """MRAS-based identifier of L and K_e, seed 001 eqs. (9.5)-(9.9) (module docstring).

    Parameters
    ----------
    params : PMSMParams
        Nominal machine.
    dt : float
        Sampling period [s].
    K_I : (float, float)
        Sum gains of (9.8) for ``1/L`` [1/(H A)] and ``K_e`` [V s/A].
    K_P : (float, float)
        Proportional gains of (9.8), same units.
    L0, Ke0 : float, optional
        Initial estimates (default: nominal).

    Use :meth:`design` to set the gains for an averaged time constant at an operating point.
    """

    where = "mras identifier"

    def __init__(self, params: PMSMParams, dt: float, K_I=(1.0, 1e-4), K_P=(0.0, 0.0),
                 L0: float | None = None, Ke0: float | None = None):
        super().__init__(params, dt, L0, Ke0)
        try:
            kI, kP = tuple(map(float, K_I)), tuple(map(float, K_P))
        except (TypeError, ValueError):
            raise ParameterError(f"{self.where}: K_I and K_P must be pairs of numbers, got {K_I!r}, {K_P!r}") from None
        if len(kI) != 2 or len(kP) != 2 or not all(math.isfinite(v) and v >= 0 for v in kI + kP):
            raise ParameterError(f"{self.where}: K_I and K_P must be pairs of finite numbers >= 0, "
                                 f"got {K_I!r}, {K_P!r}")
        self.K_I, self.K_P = kI, kP
        self.x_I = [1.0 / self.L0, self.Ke0]      # the sums of (9.8), started at the nominal
        self.x = list(self.x_I)                   # [1/L^, K^_e]

    @classmethod
    def design(cls, params: PMSMParams, dt: float, omega_e: float, i_q: float, tau: float = 0.1,
               kp: float = 0.02, **kw) -> "MRASIdentifier":
        """Gains for the averaged time constant ``tau`` [s] of both estimates at the operating
        point ``omega_e`` [rad/s], ``i_q`` [A] (steady state, ``i_d = 0``): there
        ``|A_11| = T omega_e L |i_q|``, ``|A_22| = omega_e T / L``, and the sum law contracts the
        error by ``K_I |A|`` per period, so ``K_I = T / (tau |A|)``; ``kp`` sets
        ``K_P |A|`` [-] (the proportional part's share)."""
        where = cls.where
        omega_e = _positive(where, "|omega_e|", abs(omega_e) if isinstance(omega_e, (int, float)) else omega_e)
        i_q = _positive(where, "|i_q|", abs(i_q) if isinstance(i_q, (int, float)) else i_q)
        tau = _positive(where, "tau", tau)
        L = params.Lq
        a11, a22 = dt * omega_e * L * i_q, omega_e * dt / L
        n = tau / dt
        K_I = (1.0 / (n * a11), 1.0 / (n * a22))
        K_P = (kp / a11, kp / a22)
        return cls(params, dt, K_I=K_I, K_P=K_P, **kw)

    @property
    def L(self) -> float:
        return 1.0 / self.x[0]

    @property
    def Ke(self) -> float:
        return self.x[1]

    def update(self, r: PeriodRegression) -> tuple[float, float]:
        # (9.6): d-axis error of the model with 1/L^(n-1)
        e_d = r.y_d - r.a_d * self.x[0]
        s_d = 1.0 if r.a_d > 0 else (-1.0 if r.a_d < 0 else 0.0)
        self.x_I[0] += self.K_I[0] * s_d * e_d
        x1 = self.x_I[0] + self.K_P[0] * s_d * e_d
        if x1 > 0:
            self.x[0] = x1
        else:                   # keep 1/L^ physical; the sum restarts at the last good value
            self.x_I[0] = self.x[0]
        # (9.7): q-axis error with the updated L^; A_22 = -omega_e T / L^ (sign of the model)
        e_q = r.y_q - (r.a_q - r.w * self.x[1]) * self.x[0]
        a22 = -r.w * self.x[0]
        s_q = 1.0 if a22 > 0 else (-1.0 if a22 < 0 else 0.0)
        self.x_I[1] += self.K_I[1] * s_q * e_q
        self.x[1] = self.x_I[1] + self.K_P[1] * s_q * e_q
        self.error = (e_d, e_q)
        return self.L, self.Ke
