"""MRAS speed estimation of the induction motor with a voltage-model reference (seed 001, §9.3.2).

Schauder's model-reference adaptive system (seed 001, ref. [7]; Fig. 9-15): two models of
the rotor flux in the stationary frame (complex ``alpha + j beta``) from the measured stator
current ``i_s`` and the applied voltage ``v_s``:

* the *reference* (voltage) model, which contains no speed::

      d/dt psi_v = (Lr/Lm) (v_s - Rs i_s - sigma Ls d/dt i_s)

* the *adjustable* (current) model, driven by the speed estimate ``omega_r^``::

      d/dt psi_i = (Lm/tau_r) i_s - (1/tau_r) psi_i + j omega_r^ psi_i

The speed is adapted from their misalignment, the outer product of eq. (9.26)::

      eps = psi_i x psi_v = Im(conj(psi_i) psi_v)
      omega_r^ = K_p eps + K_i integral(eps dt)

(Popov-hyperstable for ``K_p, K_i > 0``.) A pure integrator drifts with any offset, so both
models are seen through the same first-order high-pass ``s / (s + omega_c)`` (Schauder's
remedy): the reference integrates ``e_v - omega_c psi_v``; the adjustable model's rate of
change goes through the same filter. With ``omega_c`` well below the stator frequency the
filtered fluxes are the fluxes; the estimate degrades below a few ``omega_c``.

Persistent excitation, eqs. (9.27)-(9.31): the rotor resistance can be adapted beside the
speed from the in-phase part of the same error, ``eps_R = Re(conj(psi_i - Lm i_s) (psi_v -
psi_i))``; under constant flux (vector control) both errors carry the same information
and the pair (speed, Rr) is not identifiable (9.29)-(9.31); a rich AC (PRBS) component on
the d-axis current makes it so. ``adapt_Rr`` switches that law on (gain ``K_R``).

Time base: one :meth:`MRASSpeedEstimator.step` per control period with the current sample
at its end and the average voltage over it, the same convention as
:class:`drive_estimators.rotor_flux_observer.RotorFluxObserver`.
"""

from __future__ import annotations

import cmath
import math

from drive_core.errors import ParameterError
from drive_core.machines import InductionMachineParams


class MRASSpeedEstimator:
    """Voltage-model-reference MRAS speed (and optionally rotor-resistance) estimator.

    Parameters
    ----------
    params : InductionMachineParams
        The estimator's nominal machine (``Rs``, ``Rr``, ``Lls``, ``Llr``, ``Lm``, ``p``).
    dt : float
        Sampling period [s].
    K_p : float
        Proportional adaptation gain [rad/s per V^2 s^2], > 0.
    K_i : float
        Integral adaptation gain [rad/s^2 per V^2 s^2], > 0.
    omega_c : float
        Corner of the high-pass filters on both models [rad/s], > 0.
    adapt_Rr : bool
        Adapt the rotor resistance as well (the persistent-excitation experiment).
    K_R : float
        Rotor-resistance adaptation gain [ohm/s per V^2 s^2] (used with ``adapt_Rr``).
    """

    def __init__(self, params: InductionMachineParams, dt: float, K_p: float = 2000.0,
                 K_i: float = 2.0e5, omega_c: float = 5.0, adapt_Rr: bool = False,
                 K_R: float = 200.0):
        if not isinstance(params, InductionMachineParams):
            raise ParameterError(f"mras: expected InductionMachineParams, got {type(params).__name__}")
        for name, v in (("dt", dt), ("K_p", K_p), ("K_i", K_i), ("omega_c", omega_c), ("K_R", K_R)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"mras: {name} must be finite and > 0, got {v!r}")
        self.params, self.dt = params, float(dt)
        self.K_p, self.K_i, self.omega_c = float(K_p), float(K_i), float(omega_c)
        self.adapt_Rr, self.K_R = bool(adapt_Rr), float(K_R)
        self.Rs, self.Rr = params.Rs, params.Rr
        Ls, Lr, Lm = params.Ls, params.Lr, params.Lm
        self._sigma_Ls = Ls - Lm * Lm / Lr
        self._k_v = Lr / Lm
        self.psi_v = 0j        # reference model flux (filtered) [V s]
        self.psi_i = 0j        # adjustable model flux (filtered) [V s]
        self._psi_cm = 0j      # adjustable model flux, unfiltered state [V s]
        self.integral = 0.0    # integral of eps [V^2 s^3]
        self.omega_r = 0.0     # electrical speed estimate [rad/s]
        self.eps = 0.0
        self.eps_R = 0.0
        self._i_prev: complex | None = None

    @property
    def omega_m(self) -> float:
        """Mechanical speed estimate ``omega_r^ / p`` [rad/s]."""
        return self.omega_r / self.params.p

    def set_Rs(self, Rs: float) -> None:
        """Stator resistance of the reference model from now on [ohm] (a thermal estimate)."""
        if not Rs > 0:
            raise ParameterError(f"mras: Rs must be > 0, got {Rs!r}")
        self.Rs = float(Rs)

    def step(self, i_s: complex, v_s: complex) -> float:
        """Advance over the period ending with the current sample ``i_s``; returns ``omega_r^``.

        Parameters
        ----------
        i_s : complex
            Stator current ``i_alpha + j i_beta`` at the end of the period [A].
        v_s : complex
            Average applied stator voltage over the period [V].
        """
        i_s, v_s = complex(i_s), complex(v_s)
        if not (cmath.isfinite(i_s) and cmath.isfinite(v_s)):
            raise ParameterError(f"mras: non-finite input i_s={i_s}, v_s={v_s}")
        if self._i_prev is None:
            self._i_prev = i_s
            return self.omega_r
        h, wc = self.dt, self.omega_c
        i_mid = 0.5 * (i_s + self._i_prev)
        di = (i_s - self._i_prev) / h
        self._i_prev = i_s
        # reference model: back-EMF behind sigma Ls, through the high-pass-integrator
        e_v = self._k_v * (v_s - self.Rs * i_mid - self._sigma_Ls * di)
        self.psi_v += h * (e_v - wc * self.psi_v)
        # adjustable model (exact step of its linear ODE at the held speed), then the same filter
        tau_r = self.params.Lr / self.Rr
        a = complex(-1.0 / tau_r, self.omega_r)
        u = self.params.Lm / tau_r * i_mid
        psi_old = self._psi_cm
        ea = cmath.exp(a * h)
        self._psi_cm = ea * psi_old + (ea - 1.0) / a * u
        e_i = (self._psi_cm - psi_old) / h
        self.psi_i += h * (e_i - wc * self.psi_i)
        # adaptation, eq. (9.26): outer product of the two flux estimates
        self.eps = (self.psi_i.conjugate() * self.psi_v).imag
        self.integral += self.eps * h
        self.omega_r = self.K_p * self.eps + self.K_i * self.integral
        if self.adapt_Rr:
            # in-phase error against the rotor-current direction (psi_i - Lm i_s = Lr i_r):
            # a too small Rr leaves the adjustable flux too large along that direction
            self.eps_R = ((self.psi_i - self.params.Lm * i_mid).conjugate() * (self.psi_i - self.psi_v)).real
            self.Rr = max(1e-3 * self.params.Rr, self.Rr + h * self.K_R * self.eps_R)
        return self.omega_r
