"""Inertia identification over a sliding window (seed 001 §9.4.2, eqs. (9.48)-(9.53)).

At the ``m``-th read-out point (period ``T1``) the mechanical system obeys, with the
torque-constant variation lumped into the disturbance (hence the nominal :math:`K_{tn}`),

.. math::

    J\\dot\\omega[m] = K_{tn}\\,i[m] - T_{dis}[m], \\qquad
    J\\dot\\omega[m-1] = K_{tn}\\,i[m-1] - T_{dis}[m-1]          \\qquad (9.48), (9.49)

(rig sign convention: :math:`T_{dis}` opposes positive rotation; the seed writes
:math:`+T_{dis}`, which does not change what follows). Subtracting removes the (slowly
varying) disturbance (eq. (9.50)):

.. math::  J\\,\\Delta\\dot\\omega[m] = K_{tn}\\,\\Delta i[m] - \\Delta T_{dis}[m],

where :math:`\\Delta T_{dis}` is treated as zero-mean noise. Least squares over the last
``M`` read-outs (eq. (9.51)), :math:`\\sum (J\\Delta\\dot\\omega - K_{tn}\\Delta i)^2 \\to \\min`,
gives (eqs. (9.52), (9.53), the window sliding by one read-out at a time: the oldest pair
replaced by the newest)

.. math::

    \\hat J[m] = K_{tn}\\,\\frac{\\sum_{j=m-M+1}^{m}\\Delta\\dot\\omega[j]\\,\\Delta i[j]}
                              {\\sum_{j=m-M+1}^{m}\\Delta\\dot\\omega[j]^2} .

Which side carries the error (``form``, an addition to the seed). (9.51) puts the equation
error in torque units, i.e. it treats :math:`\\Delta\\dot\\omega` as exact and
:math:`\\Delta T_{dis}` as the noise. With an encoder the dominant error is the quantisation
of the position, which the acceleration change (a third difference of read positions over
:math:`T_1^2`) carries: noise on the *regressor*, which the least squares (9.52) cannot tell
from signal, so :math:`\\sum\\Delta\\dot\\omega^2` grows and :math:`\\hat J` reads low
(errors in variables; on the PMSM of the rig 3-7 % low at 4096 counts, 1.0001 J_n at
2^20 counts). ``form="acceleration"`` minimises the same equation (9.50) written per unit
inertia, :math:`\\sum (\\Delta\\dot\\omega - (K_{tn}/J)\\Delta i)^2 \\to \\min`, whose
error is the acceleration's (quantisation and :math:`\\Delta T_{dis}/J` alike):

.. math::

    \\hat J[m] = K_{tn}\\,\\frac{\\sum \\Delta i[j]^2}{\\sum \\Delta\\dot\\omega[j]\\,\\Delta i[j]} ,

unbiased by noise on the position; only noise on the (section-averaged) current biases it
(high). ``form="torque"`` is the seed's (9.52) as printed.

Samples. :meth:`InertiaIdentifier.step` takes, at each read-out ``t_m``, the speed
:math:`\\omega[m]` (from the instantaneous speed observer or any estimate) and the mean
torque current over the section that ended, :math:`\\bar i[m]` over
:math:`[t_{m-1}, t_m]`; the acceleration is the section mean
:math:`\\dot\\omega[m] = (\\omega[m] - \\omega[m-1])/T_1`, which matches :math:`\\bar i[m]`
exactly for a constant disturbance (:math:`J(\\omega[m] - \\omega[m-1]) = \\int (K_t i - T_{dis})dt`).

Known friction (an addition to the seed): (9.50) assumes :math:`\\Delta T_{dis} \\approx 0`
between neighbouring sections; a speed-proportional friction violates that exactly when the
acceleration changes (on the rig's servo :math:`B/J` = 67 1/s). ``T_known`` removes a known
part, e.g. :math:`B_n\\omega`, from the torque before the differences.

Excitation: the estimate needs acceleration changes (speed-reference steps, a
triangular speed, ...). While the window's :math:`\\sum\\Delta\\dot\\omega^2` is below
``min_excitation * M`` the previous estimate is held (``form="acceleration"``: also while
the acceleration changes the current explains, :math:`(K_{tn}/\\hat J)^2\\sum\\Delta i^2`,
are below it, or :math:`\\sum\\Delta\\dot\\omega\\Delta i \\le 0`: a window of position
noise alone must not divide by a vanishing correlation); estimates are clipped to
``[J_min, J_max]``.
"""

from __future__ import annotations

import math

from drive_core.errors import ParameterError

from .disturbance_observer import check_finite_inputs, positive_parameter

__all__ = ["InertiaIdentifier", "IDENTIFIER_FORMS"]

#: which side of (9.50) the least squares puts the error on: the seed's torque (9.52) or the acceleration
IDENTIFIER_FORMS = ("torque", "acceleration")


class InertiaIdentifier:
    """Sliding-window least-squares inertia identification, seed 001 eq. (9.53).

    Parameters
    ----------
    K_tn : float
        Nominal torque constant [N m/A], > 0.
    T1 : float
        Read-out (identification) period [s], > 0 (Fig. 9-24: 5 ms).
    M : int
        Window length in read-outs, >= 2 (Fig. 9-24: 50).
    J_init : float
        Estimate before the window has enough excitation [kg m^2], > 0.
    J_min, J_max : float
        Bounds of the estimate [kg m^2]; default ``J_init / 10`` and ``10 J_init``.
    min_excitation : float
        Least mean :math:`\\Delta\\dot\\omega^2` over the window [(rad/s^2)^2] for an update;
        default :math:`(200\\,\\mathrm{rad/s^2})^2`.
    form : str
        ``"torque"``: the seed's (9.52), error in torque units; ``"acceleration"``: the
        error in acceleration units (unbiased by the encoder's quantisation; module docstring).

    Attributes
    ----------
    J : float
        The current estimate :math:`\\hat J` [kg m^2].
    n_updates : int
        Read-outs at which the estimate was updated.
    """

    def __init__(self, K_tn: float, T1: float, M: int = 50, J_init: float = 1.0,
                 J_min: float | None = None, J_max: float | None = None,
                 min_excitation: float = 200.0 ** 2, form: str = "torque"):
        where = "inertia identifier"
        self.K_tn = positive_parameter(where, "K_tn", K_tn)
        self.T1 = positive_parameter(where, "T1", T1)
        if isinstance(M, bool) or not isinstance(M, int) or M < 2:
            raise ParameterError(f"{where} M: window length must be an integer >= 2, got {M!r}")
        self.M = M
        self.J_init = positive_parameter(where, "J_init", J_init)
        self.J_min = self.J_init / 10.0 if J_min is None else positive_parameter(where, "J_min", J_min)
        self.J_max = self.J_init * 10.0 if J_max is None else positive_parameter(where, "J_max", J_max)
        if not self.J_min <= self.J_init <= self.J_max:
            raise ParameterError(f"{where}: need J_min <= J_init <= J_max, got "
                                 f"{self.J_min:g}, {self.J_init:g}, {self.J_max:g} kg m^2")
        if isinstance(min_excitation, bool) or not isinstance(min_excitation, (int, float)) \
                or not (0.0 <= min_excitation < math.inf):
            raise ParameterError(f"{where} min_excitation: must be finite and >= 0, got {min_excitation!r}")
        self.min_excitation = float(min_excitation)
        if form not in IDENTIFIER_FORMS:
            raise ParameterError(f"{where} form: one of {', '.join(IDENTIFIER_FORMS)}, got {form!r}")
        self.form = form
        self.reset()

    def reset(self) -> None:
        """Empty the window; the estimate returns to ``J_init``."""
        self.J = self.J_init
        self.n_updates = 0
        self._dw = [0.0] * self.M      # delta of acceleration [rad/s^2]
        self._di = [0.0] * self.M      # delta of current [A]
        self._pos = 0
        self._count = 0
        self._S_wi = 0.0
        self._S_ww = 0.0
        self._S_ii = 0.0
        self._w_prev = None
        self._a_prev = None
        self._i_prev = None

    def step(self, omega_m: float, i_mean: float, T_known: float = 0.0) -> float:
        """One read-out ``t_m``: add the newest pair, drop the oldest, re-estimate (9.53).

        Parameters
        ----------
        omega_m : float
            Speed at the read-out [rad/s].
        i_mean : float
            Mean torque current over the section that ended at ``t_m`` [A].
        T_known : float
            Known part of the disturbance over the same interval [N m] (e.g. the nominal
            viscous friction :math:`B_n\\bar\\omega`), subtracted as
            :math:`K_{tn} i - T_{known}` before the differences; default 0 (the seed's form).

        Returns
        -------
        float
            :math:`\\hat J` [kg m^2].

        Raises
        ------
        InputError
            A non-finite input.
        """
        check_finite_inputs("inertia identifier", omega_m=omega_m, i_mean=i_mean, T_known=T_known)
        w_prev = self._w_prev
        self._w_prev = float(omega_m)
        if w_prev is None:
            return self.J
        a = (omega_m - w_prev) / self.T1
        i_eff = i_mean - T_known / self.K_tn
        a_prev, i_prev = self._a_prev, self._i_prev
        self._a_prev, self._i_prev = a, float(i_eff)
        if a_prev is None:
            return self.J
        dw = a - a_prev                       # (9.50): delta of acceleration
        di = i_eff - i_prev                   # (9.50): delta of current
        p = self._pos
        # sliding window (9.53): replace the oldest pair by the newest
        self._S_wi += dw * di - self._dw[p] * self._di[p]
        self._S_ww += dw * dw - self._dw[p] * self._dw[p]
        self._S_ii += di * di - self._di[p] * self._di[p]
        self._dw[p], self._di[p] = dw, di
        self._pos = (p + 1) % self.M
        self._count = min(self._count + 1, self.M)
        if self._pos == 0:
            # re-sum once per window: no drift of the running sums
            self._S_wi = math.fsum(x * y for x, y in zip(self._dw, self._di))
            self._S_ww = math.fsum(x * x for x in self._dw)
            self._S_ii = math.fsum(x * x for x in self._di)
        threshold = self.min_excitation * self.M
        if self._count < self.M or not self._S_ww > threshold:
            return self.J
        if self.form == "torque":
            J = self.K_tn * self._S_wi / self._S_ww          # (9.52)
        elif self._S_wi > 0.0 and (self.K_tn / self.J) ** 2 * self._S_ii > threshold:
            J = self.K_tn * self._S_ii / self._S_wi          # (9.50) per unit inertia
        else:
            return self.J
        self.J = min(max(J, self.J_min), self.J_max)
        self.n_updates += 1
        return self.J
