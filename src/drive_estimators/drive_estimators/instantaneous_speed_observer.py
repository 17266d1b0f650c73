"""Instantaneous speed observer with a low-resolution encoder (seed 001 §9.4.2, Fig. 9-22).

Seed 001 (Ohnishi, Matsui, Hori), eqs. (9.41)-(9.47). The encoder counter is read only every
``T1`` (read-out period, index ``m``); the speed is wanted every ``T2 = T1 / K`` (control
period, index ``k = 0 .. K`` within a section). Counting pulses over ``T2`` would give a
speed resolution of only :math:`\\Delta\\theta_q / T_2` (61 rad/s for 1024 counts/rev at
100 us); counting over ``T1`` gives a fine resolution but a ``T1``-old, held speed that
makes a fast loop unstable. The observer integrates the mechanical model between read-outs
and corrects it with the position error at each read-out.

Within section ``m`` (sign convention of the rig: :math:`\\hat T_{dis}` opposes positive
rotation, :math:`J_n\\dot\\omega = K_{tn} i - T_{dis}`):

.. math::

    T_{mech}[m,k] &= K_{tn}\\,i[m,k] - \\hat T_{dis}[m]                              && (9.41)\\\\
    \\hat\\omega[m,k] &= \\hat\\omega[m,k-1] + \\frac{T_2}{2J_n}(T_{mech}[m,k] + T_{mech}[m,k-1]) && (9.42)\\\\
    \\hat\\theta[m,k] &= \\hat\\theta[m,k-1] + \\frac{T_2}{2}(\\hat\\omega[m,k] + \\hat\\omega[m,k-1])

starting each section from the read position, :math:`\\hat\\theta[m,0] = \\theta[m]` (plus half
an encoder count: the counter truncates). At the read-out ``k = K`` the position error
(eq. (9.43)) :math:`\\Delta\\theta = \\hat\\theta[m,K] - \\theta[m+1]` is attributed to an error
of the section's initial speed and of its disturbance estimate (eqs. (9.44), (9.45)):

.. math::

    \\gamma_1\\Delta\\theta = T_1\\,\\Delta\\omega_0, \\qquad
    \\gamma_2\\Delta\\theta = \\frac{T_1^2}{2J_n}\\,\\Delta T_{dis},

and the next section starts from (eqs. (9.46), (9.47); the seed's :math:`T_{dis}` has the
opposite sign, which flips the sign of :math:`\\Delta T_{dis}` in (9.46))

.. math::

    \\hat T_{dis}[m+1] = \\hat T_{dis}[m] + \\Delta T_{dis}, \\qquad
    \\hat\\omega[m+1,0] = \\hat\\omega[m,K] - \\frac{T_1}{J_n}\\Delta T_{dis} - \\Delta\\omega_0 .

Pole placement (the seed leaves it to its ref. [22]; derived here). With constant
:math:`T_{dis}` in a section and exact position read-outs, the errors
:math:`x = [e_\\omega, (T_1/J_n) e_T]` at the section starts obey :math:`x_{m+1} = A x_m`,

.. math::

    A = \\begin{bmatrix} 1 - \\gamma_1 - 2\\gamma_2 & -1 + \\gamma_1/2 + \\gamma_2 \\\\
                        2\\gamma_2 & 1 - \\gamma_2 \\end{bmatrix},\\quad
    \\det A = 1 - \\gamma_1 - \\gamma_2,\\quad \\mathrm{tr}A = 2 - \\gamma_1 - 3\\gamma_2 ,

so a double pole at ``z = p`` (Fig. 9-24: ``p = 0.6``) needs
:math:`\\gamma_2 = (1 - p)^2/2` and :math:`\\gamma_1 = 1 - p^2 - \\gamma_2` (``p = 0``:
dead-beat, :math:`\\gamma_1 = \\gamma_2 = 1/2`); both lie in (0, 1) as the seed requires.

Known viscous friction (an addition to the seed's model, optional, ``B_n = 0`` by default):
:math:`T_{mech} = K_{tn} i - B_n\\hat\\omega - \\hat T_{dis}`, the trapezoid (9.42) solved
for :math:`\\hat\\omega[m,k]`. On the rig's servo the mechanical time constant
:math:`J/B` is only 15 ms, so a speed-proportional friction changes within one read-out
period and the piecewise-constant :math:`\\hat T_{dis}` lags it; modelling it leaves only the
load and Coulomb friction to the disturbance estimate. It adds damping to the error
dynamics (by about :math:`e^{-B_n T_1/J_n}` per read-out), so the poles placed above are
then approximate.
"""

from __future__ import annotations

import math

from drive_core.errors import ParameterError

from .disturbance_observer import check_finite_inputs, positive_parameter

__all__ = ["InstantaneousSpeedObserver", "observer_gains", "count_speed"]


def observer_gains(pole: float) -> tuple[float, float]:
    """``(gamma_1, gamma_2)`` of eqs. (9.44), (9.45) for a double error pole at ``z = pole``.

    Parameters
    ----------
    pole : float
        Pole of the section-to-section error dynamics, ``0 <= pole < 1``.

    Returns
    -------
    tuple of float
        ``gamma_1 = 1 - pole^2 - gamma_2``, ``gamma_2 = (1 - pole)^2 / 2``.
    """
    if isinstance(pole, bool) or not isinstance(pole, (int, float)) or not (0.0 <= pole < 1.0):
        raise ParameterError(f"instantaneous speed observer pole: must be in [0, 1), got {pole!r}")
    g2 = 0.5 * (1.0 - pole) ** 2
    return 1.0 - pole * pole - g2, g2


def count_speed(theta_now: float, theta_before: float, T: float) -> float:
    """Plain counting: speed [rad/s] from two encoder angles [rad] read ``T`` [s] apart."""
    return (theta_now - theta_before) / T


class InstantaneousSpeedObserver:
    """Speed every ``T2`` from an encoder read every ``T1 = K T2`` (seed 001, (9.41)-(9.47)).

    Parameters
    ----------
    J_n : float
        Nominal inertia [kg m^2], > 0 (:meth:`set_inertia` changes it, for an adaptive
        observer).
    K_tn : float
        Nominal torque constant [N m/A], > 0.
    T2 : float
        Observer (control) period [s], > 0.
    K : int
        Sub-steps per read-out, ``T1 = K T2``, >= 1.
    pole : float
        Double pole of the error dynamics per read-out, in [0, 1); default 0.6 (Fig. 9-24).
    angle_resolution : float
        Encoder count [rad] (``2 pi / counts_per_rev``); half of it is added to every
        reading (the counter truncates). 0 for an exact angle.
    B_n : float
        Known viscous friction [N m s/rad], >= 0 (default 0: all friction in ``T_dis``).

    Attributes
    ----------
    omega : float
        Speed estimate [rad/s] at the last call.
    T_dis : float
        Disturbance estimate [N m] of the current section.
    theta : float
        Position estimate [rad].
    """

    def __init__(self, J_n: float, K_tn: float, T2: float, K: int, pole: float = 0.6,
                 angle_resolution: float = 0.0, B_n: float = 0.0):
        where = "instantaneous speed observer"
        self.J_n = positive_parameter(where, "J_n", J_n)
        self.K_tn = positive_parameter(where, "K_tn", K_tn)
        self.T2 = positive_parameter(where, "T2", T2)
        if isinstance(K, bool) or not isinstance(K, int) or K < 1:
            raise ParameterError(f"{where} K: sub-steps per read-out must be an integer >= 1, got {K!r}")
        self.K = K
        self.T1 = K * self.T2
        self.pole = pole
        self.gamma1, self.gamma2 = observer_gains(pole)
        if (isinstance(angle_resolution, bool) or not isinstance(angle_resolution, (int, float))
                or not (0.0 <= angle_resolution < math.inf)):
            raise ParameterError(f"{where} angle_resolution: must be finite and >= 0 rad, "
                                 f"got {angle_resolution!r}")
        self.half_count = 0.5 * float(angle_resolution)
        if isinstance(B_n, bool) or not isinstance(B_n, (int, float)) or not (0.0 <= B_n < math.inf):
            raise ParameterError(f"{where} B_n: must be finite and >= 0 N m s/rad, got {B_n!r}")
        self.B_n = float(B_n)
        self.reset()

    def reset(self, omega: float = 0.0, T_dis: float = 0.0) -> None:
        """Forget the state; the next :meth:`step` starts at ``omega`` [rad/s] and ``T_dis`` [N m]."""
        self.omega = float(omega)
        self.T_dis = float(T_dis)
        self.theta = 0.0
        self.k = 0
        self.n_readouts = 0
        self._T_mech = 0.0
        self._started = False
        self.last_position_error = 0.0

    def set_inertia(self, J_n: float) -> None:
        """Use ``J_n`` [kg m^2] from now on (self-tuning: the identified inertia)."""
        self.J_n = positive_parameter("instantaneous speed observer", "J_n", J_n)

    @property
    def readout_due(self) -> bool:
        """True when the next :meth:`step` reads the encoder (``k`` reaches ``K``)."""
        return self._started and self.k + 1 >= self.K

    def step(self, i_a: float, theta_m: float) -> float:
        """One period ``T2``: integrate (9.41)-(9.42); at a read-out correct (9.43)-(9.47).

        Parameters
        ----------
        i_a : float
            Torque current [A] at this instant (measured or reference).
        theta_m : float
            Encoder angle [rad] (counter reading); used only at the read-outs (the first
            call and every ``K``-th call after it), ignored otherwise.

        Returns
        -------
        float
            Speed estimate [rad/s] at this instant.

        Raises
        ------
        InputError
            A non-finite input.
        """
        check_finite_inputs("instantaneous speed observer", i_a=i_a, theta_m=theta_m)
        u = self.K_tn * i_a - self.T_dis                               # (9.41) without B_n
        if not self._started:
            self.theta = theta_m + self.half_count
            self._T_mech = u - self.B_n * self.omega
            self._started = True
            return self.omega
        w_prev = self.omega
        h = 0.5 * self.T2 / self.J_n
        self.omega = (w_prev + h * (u + self._T_mech)) / (1.0 + h * self.B_n)   # (9.42)
        T_mech = u - self.B_n * self.omega
        self.theta += 0.5 * self.T2 * (self.omega + w_prev)
        self.k += 1
        if self.k >= self.K:
            theta_read = theta_m + self.half_count
            d_theta = self.theta - theta_read                           # (9.43)
            d_omega = self.gamma1 * d_theta / self.T1                   # (9.44)
            d_T = 2.0 * self.J_n * self.gamma2 * d_theta / (self.T1 * self.T1)   # (9.45)
            self.T_dis += d_T                                           # (9.46)
            self.omega = self.omega - self.T1 / self.J_n * d_T - d_omega   # (9.47)
            self.theta = theta_read
            self.k = 0
            self.n_readouts += 1
            self.last_position_error = d_theta
            T_mech = self.K_tn * i_a - self.B_n * self.omega - self.T_dis
        self._T_mech = T_mech
        return self.omega
