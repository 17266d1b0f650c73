"""Squirrel-cage induction machine: stationary-frame dq model with stick/slip friction.

States (SI, amplitude-invariant space vectors in the stator (alpha, beta) frame, rotor
quantities referred to the stator): stator flux linkage ``psi_s = (psi_sa, psi_sb)`` [V s],
rotor flux linkage ``psi_r = (psi_ra, psi_rb)`` [V s], mechanical speed ``omega_m``
[rad/s], mechanical angle ``theta_m`` [rad] (unwrapped).

.. math::

    \\frac{d\\psi_s}{dt} &= v_s - R_s\\,i_s \\\\
    \\frac{d\\psi_r}{dt} &= -R_r\\,i_r + j\\,p\\,\\omega_m\\,\\psi_r \\\\
    \\psi_s &= L_s i_s + L_m i_r,\\quad \\psi_r = L_m i_s + L_r i_r,\\quad
        L_s = L_{ls} + L_m,\\ L_r = L_{lr} + L_m \\\\
    T_e &= \\tfrac32\\,p\\,(\\psi_s \\times i_s) = \\tfrac32\\,p\\,(\\psi_{sa} i_{sb} - \\psi_{sb} i_{sa}) \\\\
    J\\,\\frac{d\\omega_m}{dt} &= T_e - B\\,\\omega_m - T_f - T_L,
        \\qquad \\frac{d\\theta_m}{dt} = \\omega_m

The mechanical equation is seed 000's eq. (1) (last line, ``P/2 Lm^2/Lr iq |imr| = Tm + J p omega
+ alpha_f omega``, ``T_e`` written in rotor-flux coordinates) with the variable friction of
its Fig. 1: viscous ``B omega_m`` plus a dry friction that is the breakaway (static) torque
``T_static`` at rest and the sliding (Coulomb) torque ``T_coulomb`` in motion, optionally
falling from one to the other over a Stribeck speed ``omega_stribeck``:
``T_f = sign(omega_m) (T_c + (T_s - T_c) exp(-|omega_m| / omega_stribeck))``. At rest,
with the driving torque ``T_d = T_e - T_L``: if ``|T_d| <= T_breakaway`` the shaft stays
exactly at rest (``omega_m = 0.0``, no chattering), otherwise it breaks away in the
direction of ``T_d`` (Karnopp model, as :mod:`drive_plant.dc_motor`).

Why flux linkages as states: the resistances ``Rs``, ``Rr`` (thermal model) and the rotor
leakage ``Llr`` (deep-bar model) are inputs of each call of :meth:`InductionMotor.advance`.
A change of ``Llr`` between calls then changes the currents, not the flux linkages, which
are continuous as physics requires (no spurious voltage impulse).

Integration: classic RK4 with ``substeps`` per call, the friction mode frozen within each
substep and the events (the speed reaching zero, the breakaway) located by regula falsi
(Illinois) re-integrating from the substep start, as in :mod:`drive_plant.dc_motor`;
compiled once (:func:`drive_plant.im_kernels.im_advance`, which any compiled composed loop
calls too). :func:`default_substeps` keeps ``h |lambda|_max <= 0.05``,
whose RK4 local error ``~(h lambda)^5/120 ~ 3e-9`` is far below the sensor resolution.

Load torque: positive ``T_L`` opposes positive rotation; constant over a call, or the
exponential segment ``T_inf + (T_L0 - T_inf) exp(-s/tau_L)`` of a first-order load machine.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.machines import InductionMachineParams

from .im_kernels import im_advance, motor_parameters



def default_substeps(params: InductionMachineParams, dt: float, omega_max: float | None = None,
                     h_lambda: float = 0.05, R_factor: float = 1.6) -> int:
    """RK4 substeps per ``dt`` so that ``h |lambda|_max <= h_lambda``.

    The electrical eigenvalues are bounded by ``R_factor (Rs/(sigma Ls) + Rr/(sigma Lr)) +
    p omega_max`` (``sigma = 1 - Lm^2/(Ls Lr)``; ``R_factor`` covers hot resistances and the
    deep-bar rise of ``Rr``).

    Parameters
    ----------
    params : InductionMachineParams
    dt : float
        Interval [s].
    omega_max : float, optional
        Highest mechanical speed expected [rad/s] (default: twice synchronous at 50 Hz).
    h_lambda : float
        Target ``h |lambda|_max``.
    R_factor : float
        Margin on the resistances.
    """
    p = params
    Ls, Lr = p.Ls, p.Lr
    sigma = 1.0 - p.Lm * p.Lm / (Ls * Lr)
    w = 2.0 * (2.0 * math.pi * 50.0) / p.p if omega_max is None else abs(omega_max)
    lam = R_factor * (p.Rs / (sigma * Ls) + p.Rr / (sigma * Lr)) + p.p * w
    return max(1, math.ceil(dt * lam / h_lambda - 1e-9))


@dataclass(frozen=True)
class SteadyState:
    """Steady state of the T-equivalent circuit (peak phasors, amplitude-invariant).

    Attributes
    ----------
    slip : float
        ``(omega_s - p omega_m) / omega_s`` [-].
    I_s, I_r : complex
        Stator and referred rotor current phasors, peak [A] (``I_r`` with the sign of the
        dq model: ``psi_r = Lm I_s + Lr I_r``).
    Psi_s, Psi_r : complex
        Stator and rotor flux-linkage phasors, peak [V s].
    T_e : float
        Electromagnetic torque ``3/2 p/omega_s |I_r|^2 Rr/s`` [N m].
    P_in : float
        Electrical input power ``3/2 Re(V I_s*)`` [W].
    P_cu_s, P_cu_r : float
        Stator and rotor Joule losses ``3/2 R |I|^2`` [W].
    P_mech : float
        Internal mechanical power ``T_e omega_m`` [W].
    power_factor : float
        ``cos(angle(V) - angle(I_s))`` [-].
    """

    slip: float
    I_s: complex
    I_r: complex
    Psi_s: complex
    Psi_r: complex
    T_e: float
    P_in: float
    P_cu_s: float
    P_cu_r: float
    P_mech: float
    power_factor: float


def steady_state(params: InductionMachineParams, V: float, omega_s: float, omega_m: float,
                 Rs: float | None = None, Rr: float | None = None,
                 Llr: float | None = None) -> SteadyState:
    """Steady state on the per-phase T-equivalent circuit at a given speed.

    Parameters
    ----------
    params : InductionMachineParams
    V : float
        Phase voltage amplitude (peak, = space-vector amplitude) [V]; ``sqrt(2) V_rms``.
    omega_s : float
        Stator angular frequency [rad/s], > 0.
    omega_m : float
        Mechanical speed [rad/s].
    Rs, Rr, Llr : float, optional
        Override the machine file's values (hot resistances, deep-bar rotor).

    Returns
    -------
    SteadyState
    """
    if not omega_s > 0:
        raise InputError(f"steady_state: omega_s must be > 0 rad/s, got {omega_s!r}")
    Rs = params.Rs if Rs is None else Rs
    Rr = params.Rr if Rr is None else Rr
    Llr = params.Llr if Llr is None else Llr
    s = (omega_s - params.p * omega_m) / omega_s
    Xm = omega_s * params.Lm
    Zs = complex(Rs, omega_s * params.Lls)
    # rotor branch as an admittance (finite at s = 0): Y_r = s / (Rr + j s X_lr)
    Yr = s / complex(Rr, s * omega_s * Llr)
    Ypar = 1.0 / complex(0.0, Xm) + Yr
    Z = Zs + 1.0 / Ypar
    Is = V / Z
    E = V - Zs * Is                      # air-gap emf  j omega_s psi_m
    Ir = -E * Yr                         # dq sign: psi_r = Lm Is + Lr Ir
    Psi_s = (V - Rs * Is) / complex(0.0, omega_s)
    Psi_r = params.Lm * Is + (Llr + params.Lm) * Ir
    P_in = 1.5 * (V * Is.conjugate()).real
    P_cu_s = 1.5 * Rs * abs(Is) ** 2
    P_cu_r = 1.5 * Rr * abs(Ir) ** 2
    P_ag = 1.5 * abs(E) ** 2 * (Yr.real)   # = 3/2 |Ir|^2 Rr / s
    T_e = P_ag * params.p / omega_s
    pf = math.cos(cmath.phase(V) - cmath.phase(Is))
    return SteadyState(s, Is, Ir, Psi_s, Psi_r, T_e, P_in, P_cu_s, P_cu_r, T_e * omega_m, pf)


class InductionMotor:
    """Induction machine state and its integrator (stationary frame, see module docstring).

    Parameters
    ----------
    params : InductionMachineParams
        ``Rs``, ``Rr`` [ohm] (defaults per step), ``Lls``, ``Llr``, ``Lm`` [H], ``p``,
        ``J`` [kg m^2], ``B`` [N m s/rad], ``T_coulomb``, ``T_static`` [N m].
    psi_s, psi_r : (float, float)
        Initial flux linkages [V s].
    omega_m, theta_m : float
        Initial speed [rad/s] and angle [rad].
    omega_stribeck : float, optional
        Stribeck speed [rad/s] of the dry friction's fall from ``T_static`` to
        ``T_coulomb``; None (default): a step at zero speed.

    Attributes
    ----------
    psi_sa, psi_sb, psi_ra, psi_rb, omega_m, theta_m : float
        The state.
    Llr : float
        Rotor leakage used by the last call (currents are computed with it).
    n_events : int
        Friction events handled (a diagnostic).
    """

    def __init__(self, params: InductionMachineParams, psi_s=(0.0, 0.0), psi_r=(0.0, 0.0),
                 omega_m: float = 0.0, theta_m: float = 0.0,
                 omega_stribeck: float | None = None):
        if not isinstance(params, InductionMachineParams):
            raise ParameterError(f"induction_motor: expected InductionMachineParams, got "
                                 f"{type(params).__name__}")
        if omega_stribeck is not None and not (math.isfinite(omega_stribeck) and omega_stribeck > 0):
            raise ParameterError(f"induction_motor: omega_stribeck must be > 0 rad/s, got {omega_stribeck!r}")
        self.params = params
        self._p = float(params.p)
        self._Lm = params.Lm
        self._Lls = params.Lls
        self._B = params.B
        self._iJ = 1.0 / params.J
        self._Tc = params.T_coulomb
        self._Tbr = params.T_breakaway
        self._ws = omega_stribeck
        self._friction = self._Tbr > 0.0
        #: parameter vector of the compiled integrator (drive_plant.im_kernels.MOTOR_FIELDS)
        self._mp = motor_parameters(params, omega_stribeck)
        self.Llr = params.Llr
        self.n_events = 0
        self.set_state(psi_s, psi_r, omega_m, theta_m)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> tuple[float, ...]:
        """``(psi_sa, psi_sb, psi_ra, psi_rb [V s], omega_m [rad/s], theta_m [rad])``."""
        return (self.psi_sa, self.psi_sb, self.psi_ra, self.psi_rb, self.omega_m, self.theta_m)

    def set_state(self, psi_s, psi_r, omega_m: float, theta_m: float) -> None:
        """Set the state; raises :class:`ParameterError` naming a non-finite component."""
        vals = (psi_s[0], psi_s[1], psi_r[0], psi_r[1], omega_m, theta_m)
        names = ("psi_sa", "psi_sb", "psi_ra", "psi_rb", "omega_m", "theta_m")
        for name, v in zip(names, vals):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"induction_motor: initial {name} must be a finite number, got {v!r}")
        (self.psi_sa, self.psi_sb, self.psi_ra, self.psi_rb,
         self.omega_m, self.theta_m) = (float(v) for v in vals)

    def _coeffs(self, Llr: float):
        """``(a, b, c)`` with ``i_s = a psi_s - b psi_r``, ``i_r = c psi_r - b psi_s``."""
        Lm = self._Lm
        Ls = self._Lls + Lm
        Lr = Llr + Lm
        D = Ls * Lr - Lm * Lm
        return Lr / D, Lm / D, Ls / D

    def currents(self, state=None, Llr: float | None = None) -> tuple[float, float, float, float]:
        """``(i_sa, i_sb, i_ra, i_rb)`` [A] from the flux linkages (``Llr`` default: last used)."""
        x = self.state if state is None else state
        a, b, c = self._coeffs(self.Llr if Llr is None else Llr)
        return (a * x[0] - b * x[2], a * x[1] - b * x[3], c * x[2] - b * x[0], c * x[3] - b * x[1])

    def electromagnetic_torque(self, state=None, Llr: float | None = None) -> float:
        """``T_e = 3/2 p (psi_s x i_s)`` [N m]."""
        x = self.state if state is None else state
        isa, isb, _, _ = self.currents(x, Llr)
        return 1.5 * self._p * (x[0] * isb - x[1] * isa)

    def magnetic_energy(self, state=None, Llr: float | None = None) -> float:
        """Stored magnetic energy ``3/4 (psi_s . i_s + psi_r . i_r)`` [J]."""
        x = self.state if state is None else state
        isa, isb, ira, irb = self.currents(x, Llr)
        return 0.75 * (x[0] * isa + x[1] * isb + x[2] * ira + x[3] * irb)

    def friction_torque(self, omega_m: float, T_drive: float) -> float:
        """Dry friction ``T_f`` [N m] besides viscous ``B omega_m`` (Fig. 1 of seed 000).

        ``T_drive = T_e - T_L`` [N m] is used at rest only.
        """
        if omega_m != 0.0:
            d = 1.0 if omega_m > 0.0 else -1.0
            return d * self._dry(abs(omega_m))
        if abs(T_drive) <= self._Tbr:
            return T_drive
        return self._dry(0.0) if T_drive > 0.0 else -self._dry(0.0)

    def _dry(self, w_abs: float) -> float:
        if self._ws is None:
            return self._Tc
        return self._Tc + (self._Tbr - self._Tc) * math.exp(-w_abs / self._ws)

    def derivatives(self, state, v_alpha: float, v_beta: float, T_L: float,
                    Rs: float | None = None, Rr: float | None = None,
                    Llr: float | None = None) -> tuple[float, ...]:
        """Right-hand side of the model (module docstring), friction included.

        Parameters
        ----------
        state : sequence of 6 floats
            ``(psi_sa, psi_sb, psi_ra, psi_rb, omega_m, theta_m)``.
        v_alpha, v_beta : float
            Stator voltage space vector [V].
        T_L : float
            Load torque [N m], positive opposes positive rotation.
        Rs, Rr, Llr : float, optional
            Stator/rotor resistance [ohm] and rotor leakage [H]; default the machine file's.

        Returns
        -------
        tuple of 6 floats
            ``(dpsi_sa, dpsi_sb, dpsi_ra, dpsi_rb [V], domega_m [rad/s^2], dtheta_m [rad/s])``.
        """
        P = self.params
        Rs = P.Rs if Rs is None else Rs
        Rr = P.Rr if Rr is None else Rr
        Llr = P.Llr if Llr is None else Llr
        x = [float(v) for v in state]
        isa, isb, ira, irb = self.currents(x, Llr)
        wr = self._p * x[4]
        Te = 1.5 * self._p * (x[0] * isb - x[1] * isa)
        Tf = self.friction_torque(x[4], Te - T_L) if self._friction else 0.0
        dw = (Te - self._B * x[4] - Tf - T_L) * self._iJ
        return (v_alpha - Rs * isa, v_beta - Rs * isb, -Rr * ira - wr * x[3],
                -Rr * irb + wr * x[2], dw, x[4])

    # ------------------------------------------------------------- integrator
    def advance(self, dt: float, v_alpha: float, v_beta: float, T_L: float = 0.0, *,
                Rs: float | None = None, Rr: float | None = None, Llr: float | None = None,
                substeps: int = 1, T_L_inf: float | None = None,
                tau_L: float | None = None) -> None:
        """Advance the state by ``dt`` with the stator voltage held.

        Parameters
        ----------
        dt : float
            Interval [s], > 0.
        v_alpha, v_beta : float
            Stator voltage space vector held over the interval (average of the inverter
            over the period) [V].
        T_L : float
            Load torque at the start of the interval [N m] (positive opposes rotation).
        Rs, Rr : float, optional
            Stator and rotor resistance for this interval [ohm] (thermal / deep-bar
            models); default the machine file's.
        Llr : float, optional
            Rotor leakage inductance for this interval [H] (deep-bar model); the flux
            linkages are continuous across a change.
        substeps : int
            RK4 substeps (see :func:`default_substeps`).
        T_L_inf, tau_L : float, optional
            Load torque ``T_L_inf + (T_L - T_L_inf) exp(-s/tau_L)`` over the interval.
        """
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0.0 or not math.isfinite(dt):
            raise InputError(f"induction_motor.advance: dt must be finite and > 0 s, got {dt!r}")
        P = self.params
        Rs = P.Rs if Rs is None else Rs
        Rr = P.Rr if Rr is None else Rr
        Llr = P.Llr if Llr is None else Llr
        for name, v in (("v_alpha", v_alpha), ("v_beta", v_beta), ("T_L", T_L)):
            if not math.isfinite(v):
                raise InputError(f"induction_motor.advance: {name} must be finite, got {v!r}")
        for name, v in (("Rs", Rs), ("Rr", Rr), ("Llr", Llr)):
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"induction_motor.advance: {name} must be finite and > 0, got {v!r}")
        n = int(substeps)
        if n < 1:
            raise InputError(f"induction_motor.advance: substeps must be >= 1, got {substeps!r}")
        if T_L_inf is None or T_L_inf == T_L:
            la, lb, lc = T_L, 0.0, 0.0
        else:
            if not tau_L or not tau_L > 0.0:
                raise InputError(f"induction_motor.advance: tau_L must be > 0 s with T_L_inf, got {tau_L!r}")
            la, lb, lc = T_L_inf, T_L - T_L_inf, 1.0 / tau_L
        self.Llr = Llr
        a, b, c = self._coeffs(Llr)
        (self.psi_sa, self.psi_sb, self.psi_ra, self.psi_rb, self.omega_m, self.theta_m,
         nev) = im_advance(self.psi_sa, self.psi_sb, self.psi_ra, self.psi_rb, self.omega_m,
                           self.theta_m, float(dt), float(v_alpha), float(v_beta), float(Rs),
                           float(Rr), a, b, c, n, float(la), float(lb), float(lc), self._mp)
        self.n_events += nev
