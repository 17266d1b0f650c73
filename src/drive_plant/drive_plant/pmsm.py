"""Surface PMSM with flux harmonics, cogging, magnet heating, saturation (seed 003, Grčar et al. 2001).

States (SI): ``i_d, i_q`` [A] (rotor frame, amplitude-invariant Park, d axis on the magnet,
``theta_e = p theta_m``), ``omega_m`` [rad/s], ``theta_m`` [rad] (unwrapped), ``T_s``
[degC] (stator: winding + iron), ``T_r`` [degC] (rotor: magnets).

Magnet flux linkage (flux-linkage form of the paper's eq. (4), see
:mod:`drive_core.pmsm_params`), scaled by the remanence ratio ``s = 1 + alpha_pm (T_r - T_ref)``:

.. math::

    \\psi_{md} = s(\\psi_{pm} + \\psi_{d6}\\cos 6\\theta_e + \\psi_{d12}\\cos 12\\theta_e),\\qquad
    \\psi_{mq} = s(\\psi_{q6}\\sin 6\\theta_e + \\psi_{q12}\\sin 12\\theta_e)

Stator flux ``psi_d = Ld i_d + psi_md``, ``psi_q = Lq i_q + psi_mq``; Faraday in the rotor
frame, ``u = R i + dpsi/dt + omega_e J psi`` (paper eq. (2), signs restored):

.. math::

    L_d \\dot i_d &= u_d - R i_d + \\omega_e L_q i_q - e_d, \\quad
    e_d = \\omega_e \\Psi_d + \\partial_T\\psi_{md}\\,\\dot T_r,\\quad
    \\Psi_d = \\psi_{md}' - \\psi_{mq} \\\\
    L_q \\dot i_q &= u_q - R i_q - \\omega_e L_d i_d - e_q, \\quad
    e_q = \\omega_e \\Psi_q + \\partial_T\\psi_{mq}\\,\\dot T_r,\\quad
    \\Psi_q = \\psi_{md} + \\psi_{mq}'

(``'`` = d/d theta_e; ``Psi_d, Psi_q`` are the paper's EMF fluxes). Torque from the
co-energy ``W' = 3/4 (Ld i_d^2 + Lq i_q^2) + 3/2 (psi_md i_d + psi_mq i_q) - W_c(theta_m)``
at constant phase currents (``di_d/dtheta_e = i_q``, ``di_q/dtheta_e = -i_d``):

.. math::

    t_e = \\tfrac32 p\\,(\\Psi_d i_d + \\Psi_q i_q + (L_d - L_q) i_d i_q)

which is the paper's eq. (2) torque (eq. (3) at ``i_d = 0``) and closes the power balance
``3/2 u.i = 3/2 R |i|^2 + d/dt(3/4 (Ld i_d^2 + Lq i_q^2)) + t_e omega_m + p_T`` exactly
(``p_T`` = the tiny exchange through the temperature dependence of the flux).

Cogging (paper eq. (19); orders in the *mechanical* angle at multiples of
``N_c = lcm(Ns, 2p)``, i.e. the paper's ``(Ns/p) nu`` per electrical revolution):
``t_c = s^2 sum (a_k cos k theta_m + b_k sin k theta_m) = -dW_c/dtheta_m``,
``W_c = -s^2 sum (a_k/k sin k theta_m - b_k/k cos k theta_m)`` (zero mean, conservative).

Mechanics: ``J domega_m/dt = t_e + t_c - B omega_m - T_c sg(omega_m) - T_fe - T_L`` with
``sg(w) = tanh(w/omega_eps)`` (regularised Coulomb friction; no stick-slip events — unlike
:mod:`drive_plant.dc_motor`, the PMSM rig runs speed-controlled away from standstill) and the
iron-loss drag ``T_fe = s^2 (k_h p sg(omega_m) + k_e p^2 omega_m)`` whose power
``P_fe = T_fe omega_m`` heats the motor.

Thermal (two nodes, :class:`drive_core.pmsm_params.PMSMThermalParams`): copper loss
``P_cu = 3/2 R_w |i|^2`` (``R_w = R (1 + alpha_cu (T_s - T_ref))``) and ``(1-f_r) P_fe`` into the
stator, ``f_r P_fe`` into the rotor; friction heat goes to the bearings (ambient). A series
resistance ``R_series`` (cables, transistors; settable, the paper's "ohmic resistance as an
adjustable parameter") adds to the voltage drop but not to the winding's heat.

Magnetic saturation (optional, :class:`drive_core.pmsm_params.SaturationParams`, default
off): the current part of each axis flux saturates with its own current,
``psi_d = F_d(i_d) + psi_md``, ``psi_q = F_q(i_q) + psi_mq`` with
``F_x(i) = L_x0 i_sat,x atan(i / i_sat,x)``, incremental inductance
``L_x,inc = F_x' = L_x0 / (1 + (i/i_sat,x)^2)``. The same Faraday law gives

.. math::

    L_{d,inc}(i_d)\\,\\dot i_d &= u_d - R i_d + \\omega_e F_q(i_q) - e_d, \\quad
    L_{q,inc}(i_q)\\,\\dot i_q = u_q - R i_q - \\omega_e F_d(i_d) - e_q, \\
    t_e &= \\tfrac32 p\\,(\\Psi_d i_d + \\Psi_q i_q + F_d(i_d) i_q - F_q(i_q) i_d)

and the power balance above holds exactly with the magnetic energy
``W_mag = 3/2 sum_x int_0^{i_x} i dF_x = 3/4 sum_x L_x0 i_sat,x^2 ln(1 + (i_x/i_sat,x)^2)``
(each ``F_x`` depends on its own current only, so ``W_mag`` is a state function and the
torque is the co-energy derivative at constant current). With ``F_x = L_x i`` all of this is
the linear model; with saturation off the linear code path runs unchanged.

Integrator: classic RK4 on plain floats, substeps from :func:`default_substeps`
(``h |lambda| <= 0.1`` for the fastest of R/L, the 12th flux harmonic ``13 omega_e``, the
highest cogging order, the regularised friction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.machines import PMSMParams
from drive_core.pmsm_params import EMFCoefficients, PMSMExtras

__all__ = ["PMSMMotor", "PowerTerms", "default_substeps", "park", "inv_park"]


def park(theta_e: float, x_alpha: float, x_beta: float) -> tuple[float, float]:
    """Stationary (alpha, beta) -> rotor (d, q) frame."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    return (c * x_alpha + s * x_beta, -s * x_alpha + c * x_beta)


def inv_park(theta_e: float, x_d: float, x_q: float) -> tuple[float, float]:
    """Rotor (d, q) -> stationary (alpha, beta) frame."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    return (c * x_d - s * x_q, s * x_d + c * x_q)


@dataclass(frozen=True)
class PowerTerms:
    """Instantaneous power flows [W] at one state (all from the model's own equations).

    ``p_in = p_cu + dW_mag/dt + p_mech_em + p_T`` (electrical port) and
    ``p_mech_em + p_cog = dE_kin/dt + p_friction + p_fe + p_load`` (shaft), where
    ``p_cog = t_c omega_m = -dW_c/dt + p_Tc``.
    """

    p_in: float        # 3/2 (u_d i_d + u_q i_q)
    p_cu: float        # 3/2 (R_w + R_series) |i|^2
    p_mech_em: float   # t_e omega_m
    p_cog: float       # t_c omega_m
    p_friction: float  # B omega^2 + T_c sg(omega) omega
    p_fe: float        # iron loss T_fe omega
    p_load: float      # T_L omega
    p_T: float         # 3/2 dT_r/dt (dpsi_md/dT i_d + dpsi_mq/dT i_q)
    p_Tc: float        # dT_r/dt dW_c/dT (cogging energy change through the temperature)


def default_substeps(params: PMSMParams, extras: PMSMExtras, dt: float, omega_m: float,
                     omega_eps: float = 0.01, h_lambda: float = 0.1, i_abs: float = 0.0) -> int:
    """RK4 substeps over ``dt`` so that ``h |lambda|_max <= h_lambda`` at speed ``omega_m``.

    With saturation the electrical pole ``R / L_inc`` grows with the current: it is taken at
    the incremental inductances at ``1.5 i_abs`` (``i_abs`` = the present ``|i_dq|`` [A];
    no effect without saturation).
    """
    p = params
    sat = extras.saturation
    L_min = min(sat.axis_flux(p.Ld, sat.i_sat_d, 1.5 * i_abs)[1],
                sat.axis_flux(p.Lq, sat.i_sat_q, 1.5 * i_abs)[1]) if sat.active else min(p.Ld, p.Lq)
    lam = max(p.R / L_min, 13.0 * p.p * abs(omega_m))
    terms = extras.cogging.terms(p.Ns, p.p)
    if terms:
        lam = max(lam, terms[-1][0] * abs(omega_m))
    tc = p.T_coulomb + extras.thermal.k_h * p.p
    if tc > 0.0:
        lam = max(lam, tc / (omega_eps * p.J))
    return max(1, math.ceil(dt * lam / h_lambda - 1e-9))


class PMSMMotor:
    """Surface PMSM of seed 003 (eqs. (2)-(4), (19)) with magnet heating.

    Parameters
    ----------
    params : PMSMParams
        ``R`` [ohm] at ``T_ref``, ``Ld``, ``Lq`` [H], ``psi_pm`` [V s] at ``T_ref``, ``p``,
        ``J`` [kg m^2], ``B`` [N m s/rad], ``Ns``, ``T_coulomb`` [N m].
    extras : PMSMExtras, optional
        Flux harmonics, cogging, thermal model, saturation (default: none of the first two,
        default thermal data, no saturation).
    i_d, i_q, omega_m, theta_m : float
        Initial state [A], [A], [rad/s], [rad].
    T_s, T_r : float, optional
        Initial stator/rotor temperatures [degC] (default ``T_amb``).
    omega_eps : float
        Speed of the friction regularisation ``tanh(omega/omega_eps)`` [rad/s].
    R_series : float
        Extra series resistance (cables, devices) [ohm], settable as an attribute.
    """

    def __init__(self, params: PMSMParams, extras: PMSMExtras | None = None, *,
                 i_d: float = 0.0, i_q: float = 0.0, omega_m: float = 0.0, theta_m: float = 0.0,
                 T_s: float | None = None, T_r: float | None = None, omega_eps: float = 0.01,
                 R_series: float = 0.0):
        if not isinstance(params, PMSMParams):
            raise ParameterError(f"pmsm: expected PMSMParams, got {type(params).__name__}")
        extras = PMSMExtras() if extras is None else extras
        if not isinstance(extras, PMSMExtras):
            raise ParameterError(f"pmsm: expected PMSMExtras, got {type(extras).__name__}")
        if not omega_eps > 0.0:
            raise ParameterError(f"pmsm: omega_eps must be > 0 rad/s, got {omega_eps!r}")
        self.params = params
        self.extras = extras
        self.omega_eps = float(omega_eps)
        f, th = extras.flux, extras.thermal
        self._p = params.p
        self._R = params.R
        self._Ld, self._Lq = params.Ld, params.Lq
        self._psi = params.psi_pm
        self._d6, self._d12, self._q6, self._q12 = f.psi_d6, f.psi_d12, f.psi_q6, f.psi_q12
        self._iJ = 1.0 / params.J
        self._B = params.B
        self._Tc = params.T_coulomb
        self._cog = extras.cogging.terms(params.Ns, params.p)
        self._th = th
        sat = extras.saturation
        self._sat = sat.active
        self._isd, self._isq = sat.i_sat_d, sat.i_sat_q
        self._kh_m = th.k_h * params.p
        self._ke_m = th.k_e * params.p ** 2
        self.R_series = float(R_series)
        T0 = th.T_amb
        self.i_d = self.i_q = self.omega_m = self.theta_m = 0.0
        self.T_s = self.T_r = T0
        self.set_state(i_d, i_q, omega_m, theta_m, T0 if T_s is None else T_s,
                       T0 if T_r is None else T_r)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> tuple[float, float, float, float, float, float]:
        """``(i_d, i_q, omega_m, theta_m, T_s, T_r)``."""
        return (self.i_d, self.i_q, self.omega_m, self.theta_m, self.T_s, self.T_r)

    def set_state(self, i_d, i_q, omega_m, theta_m, T_s=None, T_r=None) -> None:
        T_s = self.T_s if T_s is None else T_s
        T_r = self.T_r if T_r is None else T_r
        for name, v in (("i_d", i_d), ("i_q", i_q), ("omega_m", omega_m), ("theta_m", theta_m),
                        ("T_s", T_s), ("T_r", T_r)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"pmsm: {name} must be a finite number, got {v!r}")
        self.i_d, self.i_q, self.omega_m, self.theta_m = float(i_d), float(i_q), float(omega_m), float(theta_m)
        self.T_s, self.T_r = float(T_s), float(T_r)

    @property
    def theta_e(self) -> float:
        return self._p * self.theta_m

    @property
    def omega_e(self) -> float:
        return self._p * self.omega_m

    # ------------------------------------------------------- model functions
    def remanence_ratio(self, T_r: float | None = None) -> float:
        """``s = 1 + alpha_pm (T_r - T_ref)`` [-]."""
        T_r = self.T_r if T_r is None else T_r
        return 1.0 + self._th.alpha_pm * (T_r - self._th.T_ref)

    def winding_resistance(self, T_s: float | None = None) -> float:
        """``R_w = R (1 + alpha_cu (T_s - T_ref))`` [ohm] (without ``R_series``)."""
        T_s = self.T_s if T_s is None else T_s
        return self._R * (1.0 + self._th.alpha_cu * (T_s - self._th.T_ref))

    def resistance(self, T_s: float | None = None) -> float:
        """Total resistance in the voltage equation ``R_w + R_series`` [ohm]."""
        return self.winding_resistance(T_s) + self.R_series

    @property
    def J(self) -> float:
        """Inertia on the shaft now [kg m^2] (the machine's ``J`` unless :meth:`set_inertia`
        changed it)."""
        return 1.0 / self._iJ

    def set_inertia(self, J: float) -> None:
        """Change the inertia on the shaft to ``J`` [kg m^2] from now on (state unchanged).

        Used by :class:`drive_plant.load_machine.FlywheelCoupling` (seed 001 Fig. 9-24), which
        decides what the speed does at the coupling instant; the mechanical equation
        ``J domega_m/dt = ...`` of :meth:`derivatives` uses the new ``J`` from the next step on.
        """
        if isinstance(J, bool) or not isinstance(J, (int, float)) or not math.isfinite(J) or not J > 0.0:
            raise InputError(f"pmsm.set_inertia: J must be a finite number > 0 kg m^2, got {J!r}")
        self._iJ = 1.0 / float(J)

    def _flux(self, th_e):
        """Unscaled ``(psi_md, psi_mq, Psi_d, Psi_q)`` at ``th_e``."""
        c6, s6 = math.cos(6.0 * th_e), math.sin(6.0 * th_e)
        c12, s12 = c6 * c6 - s6 * s6, 2.0 * s6 * c6
        fd = self._psi + self._d6 * c6 + self._d12 * c12
        fq = self._q6 * s6 + self._q12 * s12
        gd = -6.0 * self._d6 * s6 - 12.0 * self._d12 * s12
        gq = 6.0 * self._q6 * c6 + 12.0 * self._q12 * c12
        return fd, fq, gd - fq, fd + gq

    def flux_linkage(self, theta_e: float | None = None, T_r: float | None = None) -> tuple[float, float]:
        """Magnet flux linkage ``(psi_md, psi_mq)`` [V s]."""
        th = self.theta_e if theta_e is None else theta_e
        s = self.remanence_ratio(T_r)
        fd, fq, _, _ = self._flux(th)
        return s * fd, s * fq

    def emf_flux(self, theta_e: float | None = None, T_r: float | None = None) -> tuple[float, float]:
        """The paper's EMF flux ``(Psi_d, Psi_q)`` [V s] (``e_dq = omega_e Psi_dq``)."""
        th = self.theta_e if theta_e is None else theta_e
        s = self.remanence_ratio(T_r)
        _, _, Ed, Eq = self._flux(th)
        return s * Ed, s * Eq

    def emf_coefficients(self, T_r: float | None = None) -> EMFCoefficients:
        """The paper's ``p_Psi`` (eq. (10)) of this plant at magnet temperature ``T_r``."""
        return self.extras.flux.emf_coefficients(self._psi).scaled(self.remanence_ratio(T_r))

    def back_emf(self) -> tuple[float, float]:
        """Motional back-EMF ``(e_d, e_q) = omega_e (Psi_d, Psi_q)`` [V] at the state."""
        Ed, Eq = self.emf_flux()
        return self.omega_e * Ed, self.omega_e * Eq

    def cogging_torque(self, theta_m: float | None = None, T_r: float | None = None) -> float:
        """``t_c(theta_m)`` [N m] (paper eq. (19))."""
        th = self.theta_m if theta_m is None else theta_m
        s = self.remanence_ratio(T_r)
        return s * s * sum(a * math.cos(k * th) + b * math.sin(k * th) for k, a, b in self._cog)

    def cogging_energy(self, theta_m: float | None = None, T_r: float | None = None) -> float:
        """Cogging potential ``W_c`` [J], ``t_c = -dW_c/dtheta_m``, zero mean."""
        th = self.theta_m if theta_m is None else theta_m
        s = self.remanence_ratio(T_r)
        return -s * s * sum((a * math.sin(k * th) - b * math.cos(k * th)) / k for k, a, b in self._cog)

    def current_flux(self, i_d=None, i_q=None) -> tuple[float, float, float, float]:
        """``(F_d, F_q, L_d,inc, L_q,inc)``: current part of the stator flux [V s] and the
        incremental inductances [H] (``(Ld i_d, Lq i_q, Ld, Lq)`` without saturation)."""
        i_d = self.i_d if i_d is None else i_d
        i_q = self.i_q if i_q is None else i_q
        ax = self.extras.saturation.axis_flux
        Fd, Ldi = ax(self._Ld, self._isd, i_d)
        Fq, Lqi = ax(self._Lq, self._isq, i_q)
        return Fd, Fq, Ldi, Lqi

    def electromagnetic_torque(self, i_d=None, i_q=None, theta_e=None, T_r=None) -> float:
        """``t_e = 3/2 p (Psi_d i_d + Psi_q i_q + (Ld - Lq) i_d i_q)`` [N m] (paper eqs. (2)-(3));
        with saturation ``3/2 p (Psi_d i_d + Psi_q i_q + F_d i_q - F_q i_d)`` (module docstring)."""
        i_d = self.i_d if i_d is None else i_d
        i_q = self.i_q if i_q is None else i_q
        Ed, Eq = self.emf_flux(theta_e, T_r)
        if self._sat:
            Fd, Fq, _, _ = self.current_flux(i_d, i_q)
            return 1.5 * self._p * (Ed * i_d + Eq * i_q + Fd * i_q - Fq * i_d)
        return 1.5 * self._p * (Ed * i_d + Eq * i_q + (self._Ld - self._Lq) * i_d * i_q)

    def shaft_torque(self) -> float:
        """Air-gap torque ``t_e + t_c`` [N m] (what a torque sensor behind the rotor sees, less friction)."""
        return self.electromagnetic_torque() + self.cogging_torque()

    def phase_currents(self) -> tuple[float, float, float]:
        """``(i_a, i_b, i_c)`` [A] (amplitude-invariant inverse Park/Clarke)."""
        a, b = inv_park(self.theta_e, self.i_d, self.i_q)
        return (a, -0.5 * a + 0.5 * math.sqrt(3.0) * b, -0.5 * a - 0.5 * math.sqrt(3.0) * b)

    def magnetic_energy(self, i_d=None, i_q=None) -> float:
        """``W_mag = 3/4 (Ld i_d^2 + Lq i_q^2)`` [J] (the current-dependent stored energy);
        with saturation ``3/2 sum_x int_0^{i_x} i dF_x`` (module docstring)."""
        i_d = self.i_d if i_d is None else i_d
        i_q = self.i_q if i_q is None else i_q
        if self._sat:
            en = self.extras.saturation.axis_energy
            return 1.5 * (en(self._Ld, self._isd, i_d) + en(self._Lq, self._isq, i_q))
        return 0.75 * (self._Ld * i_d * i_d + self._Lq * i_q * i_q)

    # ------------------------------------------------------------ derivatives
    def _f(self, i_d, i_q, w, th, Ts, Tr, u1, u2, TL, ab):
        p = self._p
        the = p * th
        if ab:
            c1, s1 = math.cos(the), math.sin(the)
            ud, uq = c1 * u1 + s1 * u2, -s1 * u1 + c1 * u2
        else:
            ud, uq = u1, u2
        th_p = self._th
        s = 1.0 + th_p.alpha_pm * (Tr - th_p.T_ref)
        fd, fq, Ed0, Eq0 = self._flux(the)
        we = p * w
        Rw = self._R * (1.0 + th_p.alpha_cu * (Ts - th_p.T_ref))
        R = Rw + self.R_series
        sg = math.tanh(w / self.omega_eps)
        s2 = s * s
        Tfe = s2 * (self._kh_m * sg + self._ke_m * w)
        Pfe = Tfe * w
        Pcu = 1.5 * Rw * (i_d * i_d + i_q * i_q)
        dTs = (Pcu + (1.0 - th_p.f_r) * Pfe - th_p.G_sa * (Ts - th_p.T_amb)
               - th_p.G_sr * (Ts - Tr)) / th_p.C_s
        dTr = (th_p.f_r * Pfe + th_p.G_sr * (Ts - Tr) - th_p.G_ra * (Tr - th_p.T_amb)) / th_p.C_r
        Ed, Eq = s * Ed0, s * Eq0
        a_dT = th_p.alpha_pm * dTr
        ed = we * Ed + a_dT * fd
        eq = we * Eq + a_dT * fq
        Ld, Lq = self._Ld, self._Lq
        if self._sat:
            ax = self.extras.saturation.axis_flux
            Fd, Ldi = ax(Ld, self._isd, i_d)
            Fq, Lqi = ax(Lq, self._isq, i_q)
            did = (ud - R * i_d + we * Fq - ed) / Ldi
            diq = (uq - R * i_q - we * Fd - eq) / Lqi
            te = 1.5 * p * (Ed * i_d + Eq * i_q + Fd * i_q - Fq * i_d)
        else:
            did = (ud - R * i_d + we * Lq * i_q - ed) / Ld
            diq = (uq - R * i_q - we * Ld * i_d - eq) / Lq
            te = 1.5 * p * (Ed * i_d + Eq * i_q + (Ld - Lq) * i_d * i_q)
        tc = 0.0
        for k, a, b in self._cog:
            tc += a * math.cos(k * th) + b * math.sin(k * th)
        tc *= s2
        dw = (te + tc - self._B * w - self._Tc * sg - Tfe - TL) * self._iJ
        return did, diq, dw, w, dTs, dTr

    def derivatives(self, state, u_1: float, u_2: float, T_L: float = 0.0, frame: str = "dq"):
        """Right-hand side ``d/dt (i_d, i_q, omega_m, theta_m, T_s, T_r)``.

        Parameters
        ----------
        state : sequence of 6 floats
        u_1, u_2 : float
            ``(u_d, u_q)`` with ``frame="dq"``, ``(u_alpha, u_beta)`` with ``frame="ab"`` [V].
        T_L : float
            Load torque [N m], positive opposes positive rotation.
        """
        if len(state) != 6:
            raise InputError(f"pmsm.derivatives: state must have 6 entries, got {len(state)}")
        return self._f(*map(float, state), float(u_1), float(u_2), float(T_L), _frame(frame))

    def power_terms(self, u_1: float, u_2: float, T_L: float = 0.0, frame: str = "dq") -> PowerTerms:
        """Instantaneous power flows at the current state (see :class:`PowerTerms`)."""
        ab = _frame(frame)
        i_d, i_q, w, th, Ts, Tr = self.state
        if ab:
            ud, uq = park(self.theta_e, u_1, u_2)
        else:
            ud, uq = u_1, u_2
        d = self._f(i_d, i_q, w, th, Ts, Tr, ud, uq, T_L, False)
        dTr = d[5]
        th_p = self._th
        s = self.remanence_ratio()
        fd, fq, _, _ = self._flux(self.theta_e)
        sg = math.tanh(w / self.omega_eps)
        Tfe = s * s * (self._kh_m * sg + self._ke_m * w)
        W0 = self.cogging_energy(T_r=th_p.T_ref)
        return PowerTerms(
            p_in=1.5 * (ud * i_d + uq * i_q),
            p_cu=1.5 * self.resistance() * (i_d * i_d + i_q * i_q),
            p_mech_em=self.electromagnetic_torque() * w,
            p_cog=self.cogging_torque() * w,
            p_friction=self._B * w * w + self._Tc * sg * w,
            p_fe=Tfe * w,
            p_load=T_L * w,
            p_T=1.5 * th_p.alpha_pm * dTr * (fd * i_d + fq * i_q),
            p_Tc=2.0 * s * th_p.alpha_pm * dTr * W0)

    # ------------------------------------------------------------- integrator
    def step(self, dt: float, u_1: float, u_2: float, T_L: float = 0.0, *, frame: str = "dq",
             substeps: int | None = None) -> None:
        """Advance the state by ``dt`` with the voltage held (in ``frame``) and load ``T_L``.

        Parameters
        ----------
        dt : float
            Interval [s], > 0.
        u_1, u_2 : float
            ``(u_d, u_q)`` (``frame="dq"``) or ``(u_alpha, u_beta)`` (``frame="ab"``, held in
            the stationary frame, i.e. rotating in the rotor frame over the interval) [V].
        T_L : float
            Load torque [N m], positive opposes positive rotation.
        substeps : int, optional
            RK4 substeps (default :func:`default_substeps` at the present speed).
        """
        if not dt > 0.0 or not math.isfinite(dt):
            raise InputError(f"pmsm.step: dt must be finite and > 0 s, got {dt!r}")
        for name, v in (("u_1", u_1), ("u_2", u_2), ("T_L", T_L)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"pmsm.step: {name} must be a finite number, got {v!r}")
        ab = _frame(frame)
        n = default_substeps(self.params, self.extras, dt, self.omega_m, self.omega_eps,
                             i_abs=math.hypot(self.i_d, self.i_q)) if substeps is None else int(substeps)
        if n < 1:
            raise InputError(f"pmsm.step: substeps must be >= 1, got {substeps!r}")
        h = dt / n
        half = 0.5 * h
        h6 = h / 6.0
        f = self._f
        u1, u2, TL = float(u_1), float(u_2), float(T_L)
        x = self.state
        for _ in range(n):
            k1 = f(*x, u1, u2, TL, ab)
            k2 = f(*[a + half * b for a, b in zip(x, k1)], u1, u2, TL, ab)
            k3 = f(*[a + half * b for a, b in zip(x, k2)], u1, u2, TL, ab)
            k4 = f(*[a + h * b for a, b in zip(x, k3)], u1, u2, TL, ab)
            x = tuple(a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                      for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
        if not all(math.isfinite(v) for v in x):
            raise InputError(f"pmsm.step: state became non-finite {x!r} (substeps too few?)")
        self.i_d, self.i_q, self.omega_m, self.theta_m, self.T_s, self.T_r = x


def _frame(frame: str) -> bool:
    if frame == "dq":
        return False
    if frame == "ab":
        return True
    raise InputError(f"pmsm: frame must be 'dq' or 'ab', got {frame!r}")
