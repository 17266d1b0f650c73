"""Load-torque observer for the DC machine (Luenberger observer on the mechanical states).

Model (seed 002, eq. (2), extended with the rig's friction and load; nominal parameters):

.. math::

    J \\dot\\omega_m = K_t i_a - B\\,\\omega_m - T_c\\,\\mathrm{sat}(\\omega_m/\\omega_\\varepsilon) - T_L,
    \\qquad \\dot T_L = 0

State :math:`x = [\\omega_m, T_L]^T`, input the electrical torque :math:`T_e = K_t i_a` from
the *measured* armature current minus the modelled Coulomb friction (evaluated at the
measured speed, so it enters as a known input and the error dynamics stay linear), output
the measured (encoder) speed :math:`y = \\omega_m`. The constant-load disturbance model
:math:`\\dot T_L = 0` makes :math:`\\hat T_L` converge to any constant load with zero
steady-state error; a load step is tracked with the observer's dynamics.

Discretisation: exact zero-order hold of the mechanical model over the period :math:`T_s`,

.. math::

    \\Phi = \\begin{bmatrix} e^{-aT_s} & -g/J \\\\ 0 & 1 \\end{bmatrix},\\quad
    \\Gamma = \\begin{bmatrix} g/J \\\\ 0 \\end{bmatrix},\\quad a = B/J,\\quad
    g = \\int_0^{T_s} e^{-a\\tau} d\\tau = \\frac{1 - e^{-aT_s}}{a},

as a discrete *current* (filter-form) Luenberger observer: predict
:math:`\\bar x_k = \\Phi \\hat x_{k-1} + \\Gamma u_{k-1}`, then correct with the speed
measured at :math:`t_k`: :math:`\\hat x_k = \\bar x_k + L(y_k - \\bar\\omega_k)`, so the
estimate returned by :meth:`LoadTorqueObserver.step` belongs to :math:`t_k`, the instant of
its inputs. The torque input over the period uses the mean of the currents measured at its
two ends (first-order-hold approximation of the current, which ramps within a period).
The gains place both eigenvalues of the error dynamics :math:`(I - LC)\\Phi` at
:math:`z = e^{-\\omega_o T_s}`, the image of a continuous double pole at :math:`-\\omega_o`
(:math:`\\omega_o` = ``bandwidth``): with :math:`C\\Phi = [\\phi_{11}, \\phi_{12}]`,
:math:`\\det = (1 - l_1)\\phi_{11} = p^2` and :math:`\\mathrm{tr} = 1 + p^2 - l_2\\phi_{12} = 2p`.
An initial error decays as :math:`(1 + \\omega_o t)e^{-\\omega_o t}` (2 % after
:math:`\\approx 5.8/\\omega_o`, i.e. 46 ms at the default 2 pi 20 rad/s).

The step is compiled, :func:`drive_estimators.load_torque_kernels.observer_step` (the same
kernel the fused composed run calls).

Static friction (breakaway) is not modelled: while the shaft is stuck, the unmodelled
stiction shows up in :math:`\\hat T_L`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drive_core.errors import InputError, ParameterError
from drive_core.machines import DCMachineParams

from .load_torque_kernels import observer_step

__all__ = ["LoadTorqueObserver", "ObserverEstimate"]


@dataclass(frozen=True)
class ObserverEstimate:
    """Observer output at the instant of its inputs.

    Attributes
    ----------
    T_L : float
        Estimated load torque [N m] (positive opposes positive speed).
    omega_m : float
        Estimated (filtered) shaft speed [rad/s].
    """

    T_L: float
    omega_m: float


class LoadTorqueObserver:
    """Discrete Luenberger observer of ``[omega_m, T_L]`` for the DC machine.

    Parameters
    ----------
    machine : DCMachineParams
        Nominal model: ``Kt`` [N m/A], ``J`` [kg m^2], ``B`` [N m s/rad], ``T_coulomb`` [N m].
    dt : float
        Sample period [s], > 0.
    bandwidth : float
        Observer bandwidth :math:`\\omega_o` [rad/s] (double pole), default 2 pi 20.
    omega_eps : float
        Speed [rad/s] over which the Coulomb friction's sign is smoothed
        (:math:`\\mathrm{sat}(\\omega/\\omega_\\varepsilon)`), default 1 rad/s (about the
        encoder's speed resolution at 4096 counts/rev and a 1 ms window, 1.5 rad/s).
    """

    __slots__ = ("machine", "dt", "bandwidth", "omega_eps", "_Kt", "_Tc",
                 "_p11", "_p12", "_g1", "_l1", "_l2", "_w", "_T", "_u_prev_i", "_w_prev", "_started",
                 "po")

    def __init__(self, machine: DCMachineParams, dt: float, bandwidth: float = 2.0 * math.pi * 20.0,
                 omega_eps: float = 1.0):
        if not isinstance(machine, DCMachineParams):
            raise ParameterError(f"machine: need DCMachineParams, got {type(machine).__name__}")
        for name, value in (("dt", dt), ("bandwidth", bandwidth), ("omega_eps", omega_eps)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 < value < math.inf):
                raise ParameterError(f"load torque observer {name}: must be finite and > 0, got {value!r}")
        self.machine = machine
        self.dt = float(dt)
        self.bandwidth = float(bandwidth)
        self.omega_eps = float(omega_eps)
        if self.bandwidth * self.dt > 1.0:
            raise ParameterError(
                f"load torque observer bandwidth: {bandwidth:g} rad/s too high for dt = {dt:g} s "
                f"(need bandwidth*dt <= 1)")
        J, B = machine.J, machine.B
        a = B / J
        ad = a * self.dt
        g = -math.expm1(-ad) / a if ad > 0.0 else self.dt
        p11 = math.exp(-ad)
        p12 = -g / J
        p = math.exp(-self.bandwidth * self.dt)
        self._Kt = machine.Kt
        self._Tc = machine.T_coulomb
        self._p11 = p11
        self._p12 = p12
        self._g1 = g / J
        self._l1 = 1.0 - p * p / p11
        self._l2 = (1.0 - p) ** 2 / p12
        #: parameter vector of the compiled step (load_torque_kernels.OBSERVER_FIELDS)
        self.po = np.array([self._Kt, self._Tc, p11, p12, self._g1, self._l1, self._l2,
                            self.omega_eps], dtype=np.float64)
        self.reset()

    @property
    def gains(self) -> tuple[float, float]:
        """Correction gains ``(l1 [-], l2 [N m s/rad])`` of the current observer."""
        return self._l1, self._l2

    def reset(self) -> None:
        """Forget the state; the next :meth:`step` starts at the measured speed and T_L = 0."""
        self._w = 0.0
        self._T = 0.0
        self._u_prev_i = 0.0
        self._w_prev = 0.0
        self._started = False

    def step(self, i_a: float, omega_m: float) -> ObserverEstimate:
        """Advance one period with the measurements at ``t_k``.

        Parameters
        ----------
        i_a : float
            Measured armature current [A].
        omega_m : float
            Measured (encoder) shaft speed [rad/s].

        Returns
        -------
        ObserverEstimate
            ``T_L`` [N m] and ``omega_m`` [rad/s] estimated at ``t_k``.

        Raises
        ------
        InputError
            Non-finite ``i_a`` or ``omega_m`` (the state is left unchanged).
        """
        try:
            ok = math.isfinite(i_a) and math.isfinite(omega_m)
        except TypeError:
            ok = False
        if not ok:
            for name, value, unit in (("i_a", i_a, "A"), ("omega_m", omega_m, "rad/s")):
                try:
                    good = not isinstance(value, bool) and math.isfinite(value)
                except TypeError:
                    good = False
                if not good:
                    raise InputError(f"load torque observer input {name}: must be a finite number [{unit}], "
                                     f"got {value!r}")
        self._w, self._T, self._u_prev_i, self._w_prev, self._started = observer_step(
            self._w, self._T, self._u_prev_i, self._w_prev, self._started, float(i_a),
            float(omega_m), self.po)
        return ObserverEstimate(T_L=self._T, omega_m=self._w)
