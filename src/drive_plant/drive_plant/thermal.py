"""Two-node stator/rotor thermal network with ambient (seed 000 §III.A, eq. (2)).

States: stator and rotor representative temperatures ``theta_s``, ``theta_r`` [degC].

.. math::

    C_s \\frac{d\\theta_s}{dt} &= P_s - G_s(\\theta_s - \\theta_a) - G_{sr}(\\theta_s - \\theta_r) \\\\
    C_r \\frac{d\\theta_r}{dt} &= P_r - G_r(\\theta_r - \\theta_a) - G_{sr}(\\theta_r - \\theta_s) \\\\
    G_x &= G_{x0}\\,(1 + b_x |\\omega_m|)  \\qquad (x = s, r, sr)

(seed 000 eq. (2) writes the temperatures as rises over ambient; here they are absolute and
the ambient ``theta_a`` appears explicitly). Losses, amplitude-invariant space vectors
(``|i|`` is the peak phase current, so ``3/2 R |i|^2`` is the three-phase Joule loss):

.. math::

    P_s &= \\tfrac32 R_s(\\theta_s)\\,|i_s|^2 + k_{Hs}\\,\\omega_s + k_{Fs}\\,\\omega_s^2 \\\\
    P_r &= \\tfrac32 R_r(\\theta_r)\\,|i_r|^2 + k_{Hr}\\,\\omega_r + k_{Fr}\\,\\omega_r^2

with hysteresis losses proportional to the frequency and eddy-current losses to its square
(``omega_s`` the stator, ``omega_r`` the slip angular frequency, in rad/s; the paper's model
neglects their dependence on the flux level) and the resistance laws

.. math::

    R_s(\\theta) = R_{s,ref}\\,(1 + \\alpha_{Cu}(\\theta - T_{ref})),\\quad
    R_r(\\theta) = R_{r,ref}\\,(1 + \\alpha_{Al}(\\theta - T_{ref})),

``alpha_Cu = 0.00393 /K``, ``alpha_Al = 0.00403 /K``.

Integration. With the currents, frequencies and speed held over a thermal step, the network
is linear in the temperatures - including the Joule losses, because the resistances are
linear in the temperature - so :meth:`ThermalNetwork.step` uses the exact solution
``theta(t+h) = theta_inf + exp(A h)(theta(t) - theta_inf)`` (closed-form 2x2 matrix
exponential; the compiled :func:`drive_plant.im_kernels.thermal_step`, the one
implementation the plant's period and the thermal estimator call too). It is unconditionally stable and exact for any step, so the
thermal model can run at a much slower rate than the electrical one (seed 000: "the step
size of the thermal model can be higher"); the only error is from holding the inputs,
which change on the electrical time scale while the thermal time constants are 10^2-10^3 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import ThermalParams

from .im_kernels import thermal_parameters, thermal_step


def resistance(R_ref: float, alpha: float, theta: float, T_ref: float = 20.0) -> float:
    """Linear resistance law ``R_ref (1 + alpha (theta - T_ref))`` [ohm].

    Parameters
    ----------
    R_ref : float
        Resistance at ``T_ref`` [ohm].
    alpha : float
        Temperature coefficient at ``T_ref`` [1/K] (copper 0.00393, aluminium 0.00403).
    theta, T_ref : float
        Temperature and reference temperature [degC].
    """
    return R_ref * (1.0 + alpha * (theta - T_ref))


def iron_losses(params: ThermalParams, omega_s: float, omega_r: float) -> tuple[float, float]:
    """Stator and rotor iron losses ``(k_H omega + k_F omega^2)`` [W] (seed 000 eq. (2)).

    Parameters
    ----------
    omega_s, omega_r : float
        Stator and slip (rotor-current) angular frequencies [rad/s]; signs do not matter.
    """
    ws, wr = abs(omega_s), abs(omega_r)
    return (params.k_Hs * ws + params.k_Fs * ws * ws, params.k_Hr * wr + params.k_Fr * wr * wr)


@dataclass(frozen=True)
class ThermalInputs:
    """Held inputs of one thermal step.

    Attributes
    ----------
    is_sq, ir_sq : float
        ``|i_s|^2``, ``|i_r|^2`` of the amplitude-invariant space vectors [A^2] (averages
        over the step).
    omega_s, omega_r : float
        Stator and slip angular frequencies [rad/s].
    omega_m : float
        Mechanical speed [rad/s] (conductances).
    theta_a : float
        Ambient temperature [degC].
    """

    is_sq: float
    ir_sq: float
    omega_s: float
    omega_r: float
    omega_m: float
    theta_a: float


class ThermalNetwork:
    """Two-node stator/rotor thermal model (seed 000 eq. (2)) with an exact step.

    Parameters
    ----------
    params : ThermalParams
        Capacitances, conductances and their speed coefficients, loss coefficients,
        temperature coefficients, ``T_ref`` and the default ambient.
    Rs_ref, Rr_ref : float
        Stator and (DC) rotor resistance at ``params.T_ref`` [ohm] (the machine file's
        ``Rs``, ``Rr``).
    theta_s, theta_r : float, optional
        Initial temperatures [degC] (default: the ambient).

    Attributes
    ----------
    theta_s, theta_r : float
        Present temperatures [degC].
    """

    def __init__(self, params: ThermalParams, Rs_ref: float, Rr_ref: float,
                 theta_s: float | None = None, theta_r: float | None = None):
        if not isinstance(params, ThermalParams):
            raise ParameterError(f"thermal: expected ThermalParams, got {type(params).__name__}")
        for name, v in (("Rs_ref", Rs_ref), ("Rr_ref", Rr_ref)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"thermal: {name} must be a finite number > 0 ohm, got {v!r}")
        self.params = params
        self.Rs_ref = float(Rs_ref)
        self.Rr_ref = float(Rr_ref)
        self.theta_s = float(params.T_ambient if theta_s is None else theta_s)
        self.theta_r = float(params.T_ambient if theta_r is None else theta_r)
        #: the compiled step's parameter vector (:data:`drive_plant.im_kernels.THERMAL_FIELDS`)
        self.tq = thermal_parameters(params, self.Rs_ref, self.Rr_ref)

    # -------------------------------------------------------------- outputs
    @property
    def Rs(self) -> float:
        """Stator resistance at ``theta_s`` [ohm] (copper law)."""
        p = self.params
        return resistance(self.Rs_ref, p.alpha_s, self.theta_s, p.T_ref)

    @property
    def Rr(self) -> float:
        """DC rotor resistance at ``theta_r`` [ohm] (aluminium law; the deep-bar model
        adds the slip-frequency dependence)."""
        p = self.params
        return resistance(self.Rr_ref, p.alpha_r, self.theta_r, p.T_ref)

    def losses(self, theta_s: float, theta_r: float, u: ThermalInputs) -> tuple[float, float]:
        """``(P_s, P_r)`` [W] at the given temperatures (Joule + hysteresis + eddy)."""
        p = self.params
        Fs, Fr = iron_losses(p, u.omega_s, u.omega_r)
        return (1.5 * resistance(self.Rs_ref, p.alpha_s, theta_s, p.T_ref) * u.is_sq + Fs,
                1.5 * resistance(self.Rr_ref, p.alpha_r, theta_r, p.T_ref) * u.ir_sq + Fr)

    def derivatives(self, theta_s: float, theta_r: float, u: ThermalInputs) -> tuple[float, float]:
        """Right-hand side of eq. (2): ``(dtheta_s/dt, dtheta_r/dt)`` [K/s]."""
        p = self.params
        Gs, Gr, Gsr = p.conductances(u.omega_m)
        Ps, Pr = self.losses(theta_s, theta_r, u)
        return ((Ps - Gs * (theta_s - u.theta_a) - Gsr * (theta_s - theta_r)) / p.C_s,
                (Pr - Gr * (theta_r - u.theta_a) - Gsr * (theta_r - theta_s)) / p.C_r)

    def _linear(self, u: ThermalInputs):
        """``A`` (2x2) and ``b`` of ``dtheta/dt = A theta + b`` for the held inputs."""
        p = self.params
        Gs, Gr, Gsr = p.conductances(u.omega_m)
        Fs, Fr = iron_losses(p, u.omega_s, u.omega_r)
        js = 1.5 * self.Rs_ref * u.is_sq          # Joule loss per unit of (1 + alpha dtheta)
        jr = 1.5 * self.Rr_ref * u.ir_sq
        a11 = (js * p.alpha_s - Gs - Gsr) / p.C_s
        a12 = Gsr / p.C_s
        a21 = Gsr / p.C_r
        a22 = (jr * p.alpha_r - Gr - Gsr) / p.C_r
        b1 = (js * (1.0 - p.alpha_s * p.T_ref) + Fs + Gs * u.theta_a) / p.C_s
        b2 = (jr * (1.0 - p.alpha_r * p.T_ref) + Fr + Gr * u.theta_a) / p.C_r
        return a11, a12, a21, a22, b1, b2

    def steady_state(self, u: ThermalInputs) -> tuple[float, float]:
        """Analytical steady state ``(theta_s, theta_r)`` [degC] for constant inputs.

        Raises
        ------
        InputError
            If the currents are so high that the Joule-loss growth with temperature exceeds
            the cooling (thermal runaway: no steady state).
        """
        a11, a12, a21, a22, b1, b2 = self._linear(u)
        det = a11 * a22 - a12 * a21
        if not det > 0.0 or a11 + a22 >= 0.0:
            raise InputError("thermal: no steady state (Joule losses grow faster with "
                             "temperature than the cooling; thermal runaway)")
        return ((-a22 * b1 + a12 * b2) / det, (a21 * b1 - a11 * b2) / det)

    def eigenvalues(self, u: ThermalInputs) -> tuple[float, float]:
        """Eigenvalues of the network for the held inputs [1/s] (real, negative when stable);
        the thermal time constants are ``-1/lambda``."""
        a11, a12, a21, a22, _, _ = self._linear(u)
        m = 0.5 * (a11 + a22)
        q = math.sqrt(max(m * m - (a11 * a22 - a12 * a21), 0.0))
        return m - q, m + q

    def time_constants(self, u: ThermalInputs) -> tuple[float, float]:
        """Thermal time constants ``(tau_fast, tau_slow)`` [s]."""
        l1, l2 = self.eigenvalues(u)
        return -1.0 / l1, -1.0 / l2

    def inputs(self, is_sq: float, ir_sq: float, omega_s: float, omega_r: float,
               omega_m: float, theta_a: float | None = None) -> ThermalInputs:
        """Validated :class:`ThermalInputs` (``theta_a`` None: the default ambient)."""
        vals = (is_sq, ir_sq, omega_s, omega_r, omega_m,
                self.params.T_ambient if theta_a is None else theta_a)
        for name, v in zip(("is_sq", "ir_sq", "omega_s", "omega_r", "omega_m", "theta_a"), vals):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"thermal: {name} must be a finite number, got {v!r}")
        if is_sq < 0 or ir_sq < 0:
            raise InputError(f"thermal: squared currents must be >= 0, got {is_sq!r}, {ir_sq!r}")
        return ThermalInputs(*(float(v) for v in vals))

    # ----------------------------------------------------------------- step
    def step(self, dt: float, is_sq: float, ir_sq: float, omega_s: float, omega_r: float,
             omega_m: float, theta_a: float | None = None) -> tuple[float, float]:
        """Advance by ``dt`` with the inputs held, exactly (matrix exponential).

        Parameters
        ----------
        dt : float
            Thermal step [s], > 0 (any size: the solution is exact and stable).
        is_sq, ir_sq : float
            ``|i_s|^2``, ``|i_r|^2`` [A^2] (space-vector amplitudes squared, averaged).
        omega_s, omega_r : float
            Stator and slip angular frequencies [rad/s] (iron losses).
        omega_m : float
            Mechanical speed [rad/s] (conductances).
        theta_a : float, optional
            Ambient [degC] (default ``params.T_ambient``).

        Returns
        -------
        (theta_s, theta_r) : tuple of float
            New temperatures [degC].
        """
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise InputError(f"thermal.step: dt must be finite and > 0 s, got {dt!r}")
        u = self.inputs(is_sq, ir_sq, omega_s, omega_r, omega_m, theta_a)
        ts, tr = thermal_step(self.theta_s, self.theta_r, float(dt), u.is_sq, u.ir_sq, u.omega_s,
                              u.omega_r, u.omega_m, u.theta_a, self.tq)
        if math.isnan(ts):
            a11, a12, a21, a22, _, _ = self._linear(u)
            if a11 * a22 - a12 * a21 == 0.0:
                raise InputError("thermal.step: singular network (marginal thermal runaway)")
        self.theta_s, self.theta_r = ts, tr
        return self.theta_s, self.theta_r

