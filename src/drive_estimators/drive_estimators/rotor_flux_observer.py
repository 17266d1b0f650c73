"""Minimum-order (Gopinath) rotor-flux observer of the induction motor (seed 001, §9.2.2).

The caged induction motor in the stationary (alpha-beta) frame, states stator current
``i_s`` and rotor flux linkage ``psi_r``, seed 001 eq. (9.10)::

    d/dt i_s   = A11 i_s + A12 psi_r + B1 v_s
    d/dt psi_r = A21 i_s + A22 psi_r

with, writing 2-vectors as complex numbers (``J`` = multiplication by ``j``)::

    A11 = -(Rs/(sigma Ls) + (1 - sigma)/(sigma tau_r))      A12 = c (1/tau_r - j omega_r)
    A21 = Lm/tau_r                                           A22 = -1/tau_r + j omega_r
    B1  = 1/(sigma Ls),   c = Lm/(sigma Ls Lr),   tau_r = Lr/Rr,   sigma = 1 - Lm^2/(Ls Lr)

and ``omega_r`` the electrical rotor speed ``p omega_m``. The flux is observable from the
current, and Gopinath's minimum-order observer, eq. (9.11), simulates the flux circuit and
corrects it with the current equation's residual::

    d/dt psi_r^ = A21 i_s + A22 psi_r^ + G [d/dt i_s - (A11 i_s + A12 psi_r^ + B1 v_s)]

so the estimation error ``e = psi_r - psi_r^`` obeys ``de/dt = (A22 - G A12) e = -H e``,
eq. (9.12). Every matrix here has the form ``a I + b J``, so the gain is the complex number
``G = (A22 + H) / A12``.

Pole placement (:func:`observer_gain`):

* ``"skew"`` - eqs. (9.13)-(9.14): ``H = alpha I + beta J`` skew-symmetric in its
  rotating part with ``alpha = (1 + W) Rr/Lr`` and ``beta = -omega_r``: the observer keeps
  the rotor's own rotation and speeds its decay by ``1 + W``. Then
  ``G = W / (c (1 - j omega_r tau_r))``; ``W = 0`` is the open-loop current model. Seed 001
  shows this choice minimises the sensitivity to the rotor resistance; ``W`` is bounded by
  the largest expected relative Rr error ``epsilon``, eq. (9.15) (``W < 1/epsilon``: "for
  epsilon = 0.3 less than 3 or 4").
* ``"proportional"`` - for comparison, the common choice of observer poles ``k`` times the
  motor's (``H = k (1/tau_r - j omega_r)``), the same decay rate as ``"skew"`` with
  ``k = 1 + W`` but poles that also rotate ``k`` times faster.
* ``"current_model"`` - ``G = 0`` (the indirect field-orientation flux model).

:func:`steady_state_flux_ratio` is the sinusoidal steady-state analysis of a detuned
observer (``psi_r^ / psi_r`` as a complex number), :class:`RotorFluxObserver` the discrete
observer that runs on sampled currents, applied voltages and measured speed.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from drive_core.errors import ParameterError
from drive_core.machines import InductionMachineParams

DESIGNS = ("skew", "proportional", "current_model")


@dataclass(frozen=True)
class MotorMatrices:
    """The complex coefficients of eq. (9.10) at one rotor speed (see module docstring)."""

    A11: complex
    A12: complex
    A21: complex
    A22: complex
    B1: float
    tau_r: float
    c: float

    @classmethod
    def of(cls, params: InductionMachineParams, omega_r: float, Rs: float | None = None,
           Rr: float | None = None) -> "MotorMatrices":
        """Coefficients for ``params`` at electrical rotor speed ``omega_r`` [rad/s].

        ``Rs``, ``Rr`` [ohm] override the parameter set's (a detuned or heated machine).
        """
        Rs = params.Rs if Rs is None else Rs
        Rr = params.Rr if Rr is None else Rr
        Ls, Lr, Lm = params.Ls, params.Lr, params.Lm
        sigma = 1.0 - Lm * Lm / (Ls * Lr)
        tau_r = Lr / Rr
        c = Lm / (sigma * Ls * Lr)
        return cls(A11=complex(-(Rs / (sigma * Ls) + (1.0 - sigma) / (sigma * tau_r)), 0.0),
                   A12=c * complex(1.0 / tau_r, -omega_r),
                   A21=complex(Lm / tau_r, 0.0),
                   A22=complex(-1.0 / tau_r, omega_r),
                   B1=1.0 / (sigma * Ls), tau_r=tau_r, c=c)


def observer_gain(m: MotorMatrices, omega_r: float, design: str, W: float) -> complex:
    """Observer gain ``G`` (complex: ``g1 I + g2 J``) for the pole placement ``design``.

    Parameters
    ----------
    m : MotorMatrices
        The observer's (nominal) motor coefficients at ``omega_r``.
    omega_r : float
        Electrical rotor speed [rad/s].
    design : {"skew", "proportional", "current_model"}
        Pole placement (module docstring); seed 001 eqs. (9.13)-(9.14) for ``"skew"``.
    W : float
        Weighting coefficient ``W >= 0``: decay ``(1 + W)`` times the rotor's.
    """
    if design == "current_model":
        return 0j
    if design == "skew":
        H = complex((1.0 + W) / m.tau_r, -omega_r)          # eq. (9.14)
    elif design == "proportional":
        H = (1.0 + W) * complex(1.0 / m.tau_r, -omega_r)
    else:
        raise ParameterError(f"rotor flux observer: design must be one of {', '.join(DESIGNS)}, "
                             f"got {design!r}")
    return (m.A22 + H) / m.A12                               # -H = A22 - G A12, eq. (9.12)


def steady_state_flux_ratio(params: InductionMachineParams, omega_s: float, omega_slip: float,
                            design: str, W: float, Rr_true: float | None = None,
                            Rs_true: float | None = None) -> complex:
    """``psi_r^ / psi_r`` of an observer on nominal ``params`` in sinusoidal steady state.

    The true machine (``Rr_true``, ``Rs_true``; default: the nominal values) runs at stator
    frequency ``omega_s`` [rad/s] and slip frequency ``omega_slip`` [rad/s] (electrical
    rotor speed ``omega_s - omega_slip``); its phasors (``e^{j omega_s t}``) satisfy eq.
    (9.10) with ``d/dt = j omega_s``. The observer, fed the true ``i_s`` and ``v_s``,
    settles to ``psi_r^ = [A21^ i + G (j omega_s i - A11^ i - B1^ v)] / (j omega_s - A22^ +
    G A12^)``. The ratio's modulus minus one is the flux magnitude error, its argument the
    field-orientation angle error [rad].
    """
    omega_r = omega_s - omega_slip
    tru = MotorMatrices.of(params, omega_r, Rs=Rs_true, Rr=Rr_true)
    nom = MotorMatrices.of(params, omega_r)
    psi = 1.0 + 0j
    i = (1j * omega_s - tru.A22) * psi / tru.A21
    v = (1j * omega_s * i - tru.A11 * i - tru.A12 * psi) / tru.B1
    G = observer_gain(nom, omega_r, design, W)
    den = 1j * omega_s - nom.A22 + G * nom.A12
    return (nom.A21 * i + G * (1j * omega_s * i - nom.A11 * i - nom.B1 * v)) / den


class RotorFluxObserver:
    """Discrete minimum-order rotor-flux observer, eq. (9.11), one step per control period.

    Over a period ``[t_k, t_k + dt]`` the current is taken linear between its samples, the
    applied voltage constant (the converter's average) and the speed constant; with those,
    ``d/dt psi^ = -H psi^ + u`` is integrated exactly (the observer poles may be many times
    faster than the rotor's, an explicit step would not be stable for large ``W``).

    Parameters
    ----------
    params : InductionMachineParams
        The observer's nominal machine (its ``Rs``, ``Rr`` may be updated with
        :meth:`set_resistances`, e.g. by a thermal estimator).
    dt : float
        Sampling period [s].
    design : {"skew", "proportional", "current_model"}
        Pole placement, see :func:`observer_gain`.
    W : float
        Weighting coefficient (``>= 0``).
    """

    def __init__(self, params: InductionMachineParams, dt: float, design: str = "skew",
                 W: float = 1.0):
        if not isinstance(params, InductionMachineParams):
            raise ParameterError(f"rotor flux observer: expected InductionMachineParams, got "
                                 f"{type(params).__name__}")
        if not dt > 0:
            raise ParameterError(f"rotor flux observer: dt must be > 0 s, got {dt!r}")
        if design not in DESIGNS:
            raise ParameterError(f"rotor flux observer: design must be one of {', '.join(DESIGNS)}, "
                                 f"got {design!r}")
        if not (W >= 0 and math.isfinite(W)):
            raise ParameterError(f"rotor flux observer: W must be finite and >= 0, got {W!r}")
        self.params, self.dt, self.design, self.W = params, dt, design, W
        self.Rs, self.Rr = params.Rs, params.Rr
        self.psi = 0j                  # psi_r^ (alpha + j beta) [Wb]
        self._i_prev: complex | None = None

    def set_resistances(self, Rs: float, Rr: float) -> None:
        """Use ``Rs``, ``Rr`` [ohm] from now on (a temperature estimate)."""
        if not (Rs > 0 and Rr > 0):
            raise ParameterError(f"rotor flux observer: resistances must be > 0, got Rs={Rs!r}, Rr={Rr!r}")
        self.Rs, self.Rr = Rs, Rr

    def reset(self, psi: complex = 0j) -> None:
        self.psi = complex(psi)
        self._i_prev = None

    def step(self, i_s: complex, v_s: complex, omega_r: float) -> complex:
        """Advance over the period that ended with the current sample ``i_s``.

        Parameters
        ----------
        i_s : complex
            Stator current ``i_alpha + j i_beta`` at ``t_{k+1}`` [A].
        v_s : complex
            Average applied stator voltage over ``[t_k, t_{k+1}]`` [V].
        omega_r : float
            Electrical rotor speed ``p omega_m`` [rad/s].

        Returns
        -------
        complex
            ``psi_r^`` at ``t_{k+1}`` [Wb]. The first call only stores the current.
        """
        i_s, v_s = complex(i_s), complex(v_s)
        if not (cmath.isfinite(i_s) and cmath.isfinite(v_s) and math.isfinite(omega_r)):
            raise ParameterError(f"rotor flux observer: non-finite input i_s={i_s}, v_s={v_s}, "
                                 f"omega_r={omega_r}")
        if self._i_prev is None:
            self._i_prev = i_s
            return self.psi
        m = MotorMatrices.of(self.params, omega_r, Rs=self.Rs, Rr=self.Rr)
        G = observer_gain(m, omega_r, self.design, self.W)
        i_mid = 0.5 * (i_s + self._i_prev)
        di = (i_s - self._i_prev) / self.dt
        u = m.A21 * i_mid + G * (di - m.A11 * i_mid - m.B1 * v_s)
        H = G * m.A12 - m.A22
        e = cmath.exp(-H * self.dt)
        self.psi = e * self.psi + (1.0 - e) / H * u
        self._i_prev = i_s
        return self.psi
