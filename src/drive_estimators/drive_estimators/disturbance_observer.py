"""Disturbance observer (DOB) of a one-degree-of-freedom motion system (seed 001 §9.4.1).

Seed 001 (Ohnishi, Matsui, Hori), eqs. (9.34)-(9.40). The mechanical system
:math:`J \\dot\\omega = K_t I_a - T_l` with the torque current regulated to its reference
(:math:`I_a = I_a^{ref}`, eq. (9.35)) is written with the *nominal* inertia and torque
constant, :math:`J = J_n + \\Delta J`, :math:`K_t = K_{tn} + \\Delta K_t` (eq. (9.37)). All
that is not nominal is lumped into the disturbance torque (eq. (9.38))

.. math::

    T_{dis} = T_l + \\Delta J\\,\\dot\\omega - \\Delta K_t I_a
            = T_{int} + T_{ext} + T_{frc} + (J - J_n) s\\omega + (K_{tn} - K_t) I_a ,

so that the nominal model holds exactly (eq. (9.39)):
:math:`T_{dis} = K_{tn} I_a - J_n s\\,\\omega`. The right side is known or measured, but
needs a pure differentiation (Fig. 9-18); a first-order low-pass filter of cut-off
``g`` [rad/s] makes it realisable (Fig. 9-19, eq. (9.40)):

.. math::

    \\hat T_{dis} = \\frac{g}{s + g}\\,(K_{tn} I_a - J_n s\\,\\omega)
                  = \\frac{g}{s + g}\\,(K_{tn} I_a + g J_n \\omega) - g J_n \\omega .

The second form (the one of Fig. 9-19) has no derivative: a filter state
:math:`z = \\frac{g}{s + g}(K_{tn} I_a + g J_n \\omega)` and the output
:math:`\\hat T_{dis} = z - g J_n \\omega`.

Sign convention (rig contract): a positive disturbance torque *opposes* positive rotation,
like the load torque :math:`T_L` of the DC plant; with the rig's friction and load,
:math:`T_{dis} = T_L + B\\omega + T_c\\,\\mathrm{sign}\\,\\omega + (J - J_n)\\dot\\omega +
(K_{tn} - K_t) I_a`.

Discretisation: the filter is integrated exactly for an input held over the period
(zero-order hold), :math:`z_{k+1} = e^{-gT_s} z_k + (1 - e^{-gT_s})\\,u_k` with
:math:`u_k = K_{tn} I_{a,k} + g_d J_n \\omega_k`; the estimate returned at step ``k`` is
:math:`\\hat T_{dis,k} = z_k - g_d J_n \\omega_k` (it uses the samples up to ``t_k`` and
belongs to ``t_k``), with :math:`g_d = (1 - e^{-gT_s})/T_s` (:math:`\\to g` for
:math:`gT_s \\to 0`). With :math:`g_d` in place of ``g`` the two paths of Fig. 9-19 are
exactly the discrete low-pass of :math:`K_{tn} I_{a,k-1} - J_n(\\omega_k - \\omega_{k-1})/T_s`:
the backward difference of the speed pairs with the current held over the same period, so
on the nominal model the estimate is exactly zero however the speed changes. An initial
error decays as :math:`e^{-g t}` (the DOB's only pole).

:class:`MotionModel` is the nominal mechanics all of seed 001 §9.4's cores share
(:math:`J_n`, :math:`K_{tn}`, :math:`B_n`), of the DC machine or of the PMSM (torque current
:math:`i_q`, :math:`k_t = 3/2\\,p\\,\\psi_{pm}`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.machines import DCMachineParams, MachineSpec, PMSMParams

__all__ = ["DisturbanceObserver", "MotionModel", "check_finite_inputs", "positive_parameter"]


def positive_parameter(where: str, name: str, value) -> float:
    """``value`` as a float, finite and > 0, else :class:`ParameterError` naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 < value < math.inf):
        raise ParameterError(f"{where} {name}: must be a finite number > 0, got {value!r}")
    return float(value)


def check_finite_inputs(where: str, **values) -> None:
    """Raise :class:`InputError` naming the first input that is not a finite number."""
    for name, value in values.items():
        try:
            good = not isinstance(value, bool) and math.isfinite(value)
        except TypeError:
            good = False
        if not good:
            raise InputError(f"{where} input {name}: must be a finite number, got {value!r}")


@dataclass(frozen=True)
class MotionModel:
    """Nominal one-degree-of-freedom mechanics, seed 001 eq. (9.37): :math:`J_n\\dot\\omega = K_{tn} i - T_{dis}`.

    Attributes
    ----------
    J_n : float
        Nominal inertia [kg m^2].
    K_tn : float
        Nominal torque constant [N m/A] of the torque current ``i`` (DC: the armature
        current, :math:`K_t`; PMSM: :math:`i_q`, :math:`k_t = 3/2\\,p\\,\\psi_{pm}`).
    B_n : float
        Nominal viscous friction [N m s/rad] (the STR's pole placement and known friction).
    """

    J_n: float
    K_tn: float
    B_n: float = 0.0

    def __post_init__(self):
        for name in ("J_n", "K_tn"):
            positive_parameter("motion model", name, getattr(self, name))
        b = self.B_n
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not (0.0 <= b < math.inf):
            raise ParameterError(f"motion model B_n: must be finite and >= 0 N m s/rad, got {b!r}")

    @classmethod
    def of(cls, machine) -> "MotionModel":
        """The mechanics of a DC machine (``J``, ``Kt``, ``B``) or a PMSM (``J``, ``3/2 p psi_pm``, ``B``).

        Parameters
        ----------
        machine : MotionModel, DCMachineParams, PMSMParams or MachineSpec

        Raises
        ------
        ParameterError
            Another machine type (named).
        """
        if isinstance(machine, MotionModel):
            return machine
        p = machine.parameters if isinstance(machine, MachineSpec) else machine
        if isinstance(p, DCMachineParams):
            return cls(p.J, p.Kt, p.B)
        if isinstance(p, PMSMParams):
            from drive_core.pmsm_params import torque_constant

            return cls(p.J, torque_constant(p), p.B)
        kind = machine.machine if isinstance(machine, MachineSpec) else type(machine).__name__
        raise ParameterError(f"robust motion control: needs a dc or pmsm machine, got {kind!r}")


class DisturbanceObserver:
    """Discrete disturbance observer, seed 001 eq. (9.40) / Fig. 9-19.

    Parameters
    ----------
    J_n : float
        Nominal inertia :math:`J_n` [kg m^2], > 0.
    K_tn : float
        Nominal torque constant :math:`K_{tn}` [N m/A], > 0.
    g : float
        Cut-off angular frequency of the first-order low-pass filter [rad/s], > 0.
    dt : float
        Sample period :math:`T_s` [s], > 0; ``g * dt <= 1`` is required (a filter faster
        than the sampling is meaningless).

    Attributes
    ----------
    T_dis : float
        The last estimate :math:`\\hat T_{dis}` [N m] (0 before the first step).
    """

    __slots__ = ("J_n", "K_tn", "g", "dt", "_a", "_gJ", "_gJw", "_z", "_started", "T_dis")

    def __init__(self, J_n: float, K_tn: float, g: float, dt: float):
        where = "disturbance observer"
        self.J_n = positive_parameter(where, "J_n", J_n)
        self.K_tn = positive_parameter(where, "K_tn", K_tn)
        self.g = positive_parameter(where, "g", g)
        self.dt = positive_parameter(where, "dt", dt)
        if self.g * self.dt > 1.0:
            raise ParameterError(f"{where} g: cut-off {g:g} rad/s too high for dt = {dt:g} s "
                                 f"(need g*dt <= 1)")
        self._a = math.exp(-self.g * self.dt)
        self._gJ = -math.expm1(-self.g * self.dt) / self.dt * self.J_n   # g_d J_n
        self.reset()

    def reset(self, T_dis: float = 0.0) -> None:
        """Forget the state; the next :meth:`step` starts with the estimate ``T_dis`` [N m]."""
        self._z = float(T_dis)
        self._gJw = 0.0
        self._started = False
        self.T_dis = float(T_dis)

    def estimate(self, omega_m: float) -> float:
        """The estimate at ``t_k`` from the filter state and the speed at ``t_k`` (first phase).

        Parameters
        ----------
        omega_m : float
            Measured shaft speed :math:`\\omega` [rad/s] at ``t_k``.

        Returns
        -------
        float
            :math:`\\hat T_{dis}` [N m] at ``t_k`` (positive opposes positive rotation).

        Raises
        ------
        InputError
            A non-finite speed (the state is left unchanged).
        """
        check_finite_inputs("disturbance observer", omega_m=omega_m)
        gJw = self._gJ * omega_m
        if not self._started:
            # start at rest with the given estimate: z = T_dis + g J_n omega
            self._z = self.T_dis + gJw
            self._started = True
        self._gJw = gJw
        self.T_dis = self._z - gJw
        return self.T_dis

    def update(self, i_a: float) -> None:
        """Advance the filter over ``[t_k, t_k+1]`` with the torque current applied (second phase).

        Parameters
        ----------
        i_a : float
            Torque current :math:`I_a` [A] held over the period: the current reference of
            eq. (9.35) (Fig. 9-19) or the measured armature current.

        Raises
        ------
        InputError
            A non-finite current, or :meth:`estimate` not called first.
        """
        check_finite_inputs("disturbance observer", i_a=i_a)
        if not self._started:
            raise InputError("disturbance observer: update() before the first estimate()")
        self._z = self._a * self._z + (1.0 - self._a) * (self.K_tn * i_a + self._gJw)

    def step(self, i_a: float, omega_m: float) -> float:
        """:meth:`estimate` at ``t_k`` then :meth:`update` with ``i_a`` (standalone observer).

        Parameters
        ----------
        i_a : float
            Torque current [A] at ``t_k`` (held over the period).
        omega_m : float
            Measured shaft speed [rad/s] at ``t_k``.

        Returns
        -------
        float
            :math:`\\hat T_{dis}` [N m] at ``t_k``.
        """
        check_finite_inputs("disturbance observer", i_a=i_a, omega_m=omega_m)
        T = self.estimate(omega_m)
        self.update(i_a)
        return T
