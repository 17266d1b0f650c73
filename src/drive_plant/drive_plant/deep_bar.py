"""Deep-bar (skin) effect of a Boucherot-type rotor bar and its three-section ladder (seed 000 §III.B).

Analytical solution (seed 000, eq. (3), the generalisation of the rectangular-bar solution
to a bar whose width ``b(z)`` varies with the depth ``z``; ``z = 0`` at the top of the bar,
next to the air gap, ``z = h`` at the slot bottom). The slot is filled by the bar and the
iron is ideal (``mu -> inf``), so the slot field is tangential, ``H(z)``, and the current
density axial, ``J(z) = sigma E(z)``. With phasors at the angular frequency ``omega``:

.. math::

    \\frac{d\\,(b H)}{dz} &= -\\sigma\\, b(z)\\, E
        && \\text{(Ampere: } b(z)H(z) = \\text{current below } z\\text{)} \\\\
    \\frac{dE}{dz} &= -j\\omega\\mu_0\\, H
        && \\text{(Faraday: deeper filaments link more slot flux)}

with ``H(h) = 0`` at the slot bottom and ``b(0) H(0) = I``. Eliminating ``H`` gives the
diffusion equation ``d/dz (b dE/dz) = j omega mu0 sigma b E``. The bar's impedance per unit
length follows from the Poynting flux through the slot top (eq. (3), whose side-wall terms
vanish here because the iron is ideal and the bar fills the slot):

.. math::

    P + jQ = \\tfrac12 E(0) H^*(0) b(0) = \\tfrac12 |I|^2 (R_r + j\\omega L_r)
    \\quad\\Rightarrow\\quad R_r + j\\omega L_r = E(0) / (b(0) H(0)).

It is solved exactly on a stack of layers of constant width (the top bar and the neck are
single layers, the trapezoidal bottom bar is sliced finely with the mid-layer width, which
keeps the DC resistance exact): within a layer of width ``b`` and thickness ``d``, with
``k = sqrt(j omega mu0 sigma)``, going up by ``d``

.. math::

    \\begin{pmatrix} E \\\\ F \\end{pmatrix}_{\\text{top}} =
    \\begin{pmatrix} \\cosh kd & j\\omega\\mu_0 \\frac{d}{b}\\,\\mathrm{shc}(kd) \\\\
                     \\sigma b d\\,\\mathrm{shc}(kd) & \\cosh kd \\end{pmatrix}
    \\begin{pmatrix} E \\\\ F \\end{pmatrix}_{\\text{bottom}},
    \\qquad F = bH,\\ \\mathrm{shc}(x) = \\sinh(x)/x,

the hyperbolic functions that make the analytical solution slow for real time. At DC it
gives ``Rr(0) = 1/(sigma A)`` and ``Lr(0) = mu0 int_0^h (A_below(z)/A)^2 / b(z) dz``.

Ladder (seed 000 Fig. 3): three cascaded pi sections, six shunt resistances and three
series inductances per unit length (:class:`drive_core.im_params.LadderParams`); the
resistances scale with the resistivity, ``R(theta) = R(T_ref)(1 + alpha (theta - T_ref))``,
the inductances do not. Since the diffusion equation only contains ``omega sigma``, the
analytical solution obeys the same similarity, ``Z(f; theta) = k Z(f / k; T_ref)`` with
``k = 1 + alpha (theta - T_ref)``, and a ladder fitted at ``T_ref`` is valid at every
temperature: the rotor heating enters the deep-bar model through the conductivity.

Fit (seed 000 eq. (4), rebuilt; the text extract garbles it): Nelder-Mead on the
logarithms of the nine ladder elements minimising

.. math::

    \\mathrm{Error} = \\sum_{f\\in F} \\Big[\\big(\\tfrac1f\\big)^{c_r}
        \\big(R_r^{an}-R_r^{calc}\\big)^2
        + P_{rl}\\big(\\tfrac1f\\big)^{c_l}\\big(X_r^{an}-X_r^{calc}\\big)^2\\Big],
    \\qquad X = 2\\pi f L,

with ``f`` in Hz, ``cr = 2``, ``cl = 2.5`` (the weights raise the importance of the low
slip frequencies where the drive runs; since ``X`` grows with ``f``, ``cl > cr`` keeps the
reactance errors from dominating at high frequencies) and ``Prl = 100`` (reactance vs
resistance balance). The start point is the physical discretisation of the bar into three
depth segments (the "rectangular solution" start of the paper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import MU0, BoucherotBar, DeepBarRotorParams, LadderParams

from .im_kernels import deep_bar_parameters, deep_bar_rotor, ladder_bar

#: seed 000 weights of eq. (4)
CR, CL, PRL = 2.0, 2.5, 100.0
#: default fit band [Hz]: slip frequencies from near synchronism to plugging at 2 x 50 Hz
F_FIT = np.geomspace(0.5, 100.0, 60)


# --------------------------------------------------------------- analytical
def _layers(bar: BoucherotBar, n_bottom: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Layer widths and thicknesses [m] from the top of the bar down."""
    b, d = [bar.b_top], [bar.h_top]
    if bar.h_neck > 0.0:
        b.append(bar.b_neck)
        d.append(bar.h_neck)
    dz = bar.h_bottom / n_bottom
    zm = (np.arange(n_bottom) + 0.5) / n_bottom
    bb = bar.b_bottom_upper + (bar.b_bottom_lower - bar.b_bottom_upper) * zm
    return np.concatenate([b, bb]), np.concatenate([d, np.full(n_bottom, dz)])


def _shc(x: np.ndarray) -> np.ndarray:
    small = np.abs(x) < 1e-6
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 + x * x / 6.0, np.sinh(xs) / xs)


def analytical_impedance(f, bar: BoucherotBar | None = None, theta: float | None = None,
                         n_bottom: int = 200) -> np.ndarray:
    """Bar impedance per unit length ``Rr + j omega Lr`` [ohm/m] (seed 000 eq. (3)).

    Parameters
    ----------
    f : float or array_like
        Frequency of the bar current (slip frequency) [Hz], >= 0.
    bar : BoucherotBar, optional
        Bar geometry and material (default: the rig's bar).
    theta : float, optional
        Bar temperature [degC] (default ``bar.T_ref``); the conductivity falls with it.
    n_bottom : int
        Layers of the trapezoidal bottom bar.

    Returns
    -------
    numpy.ndarray of complex
        Impedance per unit length [ohm/m], one per frequency.
    """
    bar = bar or BoucherotBar()
    sigma = bar.sigma(bar.T_ref if theta is None else theta)
    f = np.atleast_1d(np.asarray(f, dtype=float))
    if np.any(f < 0) or not np.all(np.isfinite(f)):
        raise InputError("deep_bar.analytical_impedance: f must be finite and >= 0 Hz")
    w = 2.0 * np.pi * f
    k = np.sqrt(1j * w * MU0 * sigma)
    widths, thick = _layers(bar, n_bottom)
    E = np.ones_like(k)
    F = np.zeros_like(k)
    for b, d in zip(widths[::-1], thick[::-1]):       # from the slot bottom up
        x = k * d
        c = np.cosh(x)
        s = _shc(x)
        E, F = c * E + (1j * w * MU0 * d / b) * s * F, (sigma * b * d) * s * E + c * F
        scale = np.maximum(np.abs(E), 1e-300)         # keep the ratio, avoid overflow
        E, F = E / scale, F / scale
    return E / F


def analytical_RL(f, bar: BoucherotBar | None = None, theta: float | None = None,
                  n_bottom: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """``(Rr [ohm/m], Lr [H/m])`` of the bar (analytical solution); ``Lr(0)`` as the limit."""
    f = np.atleast_1d(np.asarray(f, dtype=float))
    fz = np.where(f > 0.0, f, 1e-6)                   # Lr at DC: the (flat) low-f limit
    Z = analytical_impedance(fz, bar, theta, n_bottom)
    return Z.real, Z.imag / (2.0 * np.pi * fz)


def dc_values(bar: BoucherotBar | None = None, theta: float | None = None,
              n: int = 20001) -> tuple[float, float]:
    """Closed-form DC values ``(1/(sigma A) [ohm/m], mu0 int (A_below/A)^2/b dz [H/m])``.

    Independent of the layer solution (quadrature of the width profile), used to check it.
    """
    bar = bar or BoucherotBar()
    sigma = bar.sigma(bar.T_ref if theta is None else theta)
    z = np.linspace(0.0, bar.depth, n)
    b = bar.width(z)
    # area below z: A - cumulative area above z (trapezoid, exact for the linear parts
    # except at the steps, which the fine grid resolves)
    above = np.concatenate([[0.0], np.cumsum(0.5 * (b[1:] + b[:-1]) * np.diff(z))])
    A = bar.area
    integrand = ((A - above) / A) ** 2 / b
    L0 = MU0 * float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(z)))
    return 1.0 / (sigma * A), L0


# ------------------------------------------------------------------- ladder
def _split(params) -> tuple[Sequence[float], Sequence[float]]:
    if isinstance(params, LadderParams):
        return params.resistances, params.inductances
    R, L = params
    if len(R) != 2 * len(L):
        raise ParameterError("deep_bar: a ladder needs two resistances per inductance "
                             f"(pi sections), got {len(R)} and {len(L)}")
    return R, L


def ladder_impedance(params, f, theta: float | None = None, alpha: float | None = None,
                     T_ref: float | None = None) -> np.ndarray:
    """Input impedance per unit length [ohm/m] of the pi ladder (seed 000 Fig. 3).

    Parameters
    ----------
    params : LadderParams or (resistances, inductances)
        The ladder; a pair of sequences gives any number of sections (``2 n`` shunt
        resistances ``R1a, R1b, R2a, ...`` [ohm/m], ``n`` series inductances [H/m]).
    f : float or array_like
        Frequency [Hz].
    theta : float, optional
        Bar temperature [degC]: the resistances are scaled by ``1 + alpha (theta - T_ref)``.
    alpha, T_ref : float, optional
        Temperature coefficient [1/K] (default aluminium) and reference temperature [degC]
        (default ``params.T_ref`` or 20 degC).

    Returns
    -------
    numpy.ndarray of complex
    """
    R, L = _split(params)
    if theta is not None:
        from drive_core.im_params import ALPHA_ALUMINIUM

        a = ALPHA_ALUMINIUM if alpha is None else alpha
        t0 = T_ref if T_ref is not None else getattr(params, "T_ref", 20.0)
        kt = 1.0 + a * (theta - t0)
        R = [r * kt for r in R]
    w = 2.0 * np.pi * np.atleast_1d(np.asarray(f, dtype=float))
    n = len(L)
    Z = np.full(w.shape, complex(R[-1]))              # far shunt of the last section
    for k in range(n - 1, -1, -1):
        Z = 1j * w * L[k] + Z                         # series inductance
        Ra = R[2 * k]
        Z = Ra * Z / (Ra + Z)                         # port-side shunt
        if k > 0:
            Rb = R[2 * k - 1]                         # far shunt of the previous section
            Z = Rb * Z / (Rb + Z)
    return Z


def ladder_RL(params, f, theta: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(R [ohm/m], L [H/m])`` of the ladder; ``L(0)`` as the low-frequency limit."""
    f = np.atleast_1d(np.asarray(f, dtype=float))
    fz = np.where(f > 0.0, f, 1e-6)
    Z = ladder_impedance(params, fz, theta)
    return Z.real, Z.imag / (2.0 * np.pi * fz)


def fit_error(Z_an: np.ndarray, Z_calc: np.ndarray, f: np.ndarray, cr: float = CR,
              cl: float = CL, Prl: float = PRL) -> float:
    """Seed 000 eq. (4): ``sum (1/f)^cr dR^2 + Prl (1/f)^cl dX^2`` [ohm^2/m^2], f in Hz."""
    dR = Z_an.real - Z_calc.real
    dX = Z_an.imag - Z_calc.imag
    return float(np.sum(f ** -cr * dR * dR + Prl * f ** -cl * dX * dX))


@dataclass(frozen=True)
class LadderFit:
    """Result of :func:`fit_ladder`.

    Attributes
    ----------
    params : LadderParams or tuple
        Fitted ladder (``LadderParams`` for three sections, else ``(R, L)`` tuples).
    residual : float
        Normalised residual ``sqrt(Error / Error_0)`` [-], ``Error_0`` = eq. (4) with the
        ladder replaced by zero (the weighted norm of the analytical solution).
    error : float
        Eq. (4) at the optimum [ohm^2/m^2].
    max_rel_R, max_rel_L : float
        Largest relative deviation of ``Rr`` and ``Lr`` over the band [-].
    f : numpy.ndarray
        Fit frequencies [Hz].
    sections : int
    nfev : int
        Error evaluations used.
    """

    params: Any
    residual: float
    error: float
    max_rel_R: float
    max_rel_L: float
    f: np.ndarray = field(repr=False)
    sections: int = 3
    nfev: int = 0


def initial_ladder(bar: BoucherotBar, sections: int = 3) -> tuple[list, list]:
    """Physical discretisation of the bar into ``sections`` equal-depth segments.

    Segment ``k`` of area ``A_k`` contributes the conductance ``sigma A_k``, half to each
    shunt of its pi (``Ra = Rb = 2/(sigma A_k)``); its series inductance is the slot
    permeance across it, ``L_k = mu0 int_seg dz / b(z)``.
    """
    edges = np.linspace(0.0, bar.depth, sections + 1)
    R, L = [], []
    for z0, z1 in zip(edges[:-1], edges[1:]):
        z = np.linspace(z0, z1, 401)
        b = bar.width(z)
        A = float(np.sum(0.5 * (b[1:] + b[:-1]) * np.diff(z)))
        inv = 1.0 / b
        perm = float(np.sum(0.5 * (inv[1:] + inv[:-1]) * np.diff(z)))
        R += [2.0 / (bar.sigma_ref * A)] * 2
        L.append(MU0 * perm)
    return R, L


def fit_ladder(bar: BoucherotBar | None = None, f=None, sections: int = 3, cr: float = CR,
               cl: float = CL, Prl: float = PRL, x0=None, restarts: int = 3,
               maxiter: int = 6000) -> LadderFit:
    """Fit the pi ladder to the analytical solution by Nelder-Mead on eq. (4).

    Parameters
    ----------
    bar : BoucherotBar, optional
        Bar (default: the rig's bar), at its ``T_ref``.
    f : array_like, optional
        Frequencies [Hz] (default :data:`F_FIT`, 0.5-100 Hz, 60 points log-spaced).
    sections : int
        Number of pi sections (3 in the paper; 1 for comparison).
    cr, cl, Prl : float
        Eq. (4) weights (seed 000: 2, 2.5, 100).
    x0 : (R, L), optional
        Start ladder; default :func:`initial_ladder`.
    restarts : int
        Nelder-Mead runs, each restarted from the previous optimum (a fresh simplex).
    maxiter : int
        Iterations per run.

    Returns
    -------
    LadderFit
    """
    from scipy.optimize import minimize

    bar = bar or BoucherotBar()
    f = F_FIT if f is None else np.asarray(f, dtype=float)
    if np.any(f <= 0):
        raise InputError("deep_bar.fit_ladder: fit frequencies must be > 0 Hz")
    Z_an = analytical_impedance(f, bar)
    R0, L0 = x0 if x0 is not None else initial_ladder(bar, sections)
    n = len(L0)
    x = np.log(np.concatenate([R0, L0]))
    # scale-free objective: eq. (4) divided by its value for a zero ladder
    norm = fit_error(Z_an, np.zeros_like(Z_an), f, cr, cl, Prl)

    def obj(xv):
        v = np.exp(xv)
        return fit_error(Z_an, ladder_impedance((v[:2 * n], v[2 * n:]), f), f, cr, cl, Prl) / norm

    nfev = 0
    for _ in range(max(1, restarts)):
        res = minimize(obj, x, method="Nelder-Mead",
                       options={"maxiter": maxiter, "maxfev": 2 * maxiter, "xatol": 1e-7,
                                "fatol": 1e-14, "adaptive": True})
        nfev += res.nfev
        x = res.x
    v = np.exp(x)
    R, L = [float(r) for r in v[:2 * n]], [float(l) for l in v[2 * n:]]
    Zc = ladder_impedance((R, L), f)
    err = fit_error(Z_an, Zc, f, cr, cl, Prl)
    w = 2.0 * np.pi * f
    rel_R = float(np.max(np.abs(Zc.real / Z_an.real - 1.0)))
    rel_L = float(np.max(np.abs((Zc.imag / w) / (Z_an.imag / w) - 1.0)))
    if n == 3:
        params = LadderParams(R1a=R[0], R1b=R[1], R2a=R[2], R2b=R[3], R3a=R[4], R3b=R[5],
                              L1=L[0], L2=L[1], L3=L[2], T_ref=bar.T_ref)
    else:
        params = (tuple(R), tuple(L))
    return LadderFit(params, math.sqrt(err / norm), err, rel_R, rel_L, f, n, int(nfev))


# ------------------------------------------------------ rotor-branch mapping
class DeepBarRotor:
    """Rotor resistance and leakage inductance at a slip frequency and temperature.

    ``Rr(f, theta) = Rr_ref [ (1 - share_R) k_theta + share_R R_lad(f, theta) / R_lad(0, T_ref) ]``
    and ``Llr(f, theta) = Llr_ref [ (1 - share_L) + share_L L_lad(f, theta) / L_lad(0) ]``,
    ``k_theta = 1 + alpha (theta - T_ref)`` (see :class:`~drive_core.im_params.DeepBarRotorParams`).
    The mapping is the compiled :func:`drive_plant.im_kernels.deep_bar_rotor` (the ladder
    :func:`~drive_plant.im_kernels.ladder_bar`), the one implementation the plant's per-period
    update and the deep-bar estimator call too; this class validates the inputs.

    Parameters
    ----------
    Rr_ref : float
        DC rotor resistance referred to the stator at ``T_ref`` [ohm] (machine file ``Rr``).
    Llr_ref : float
        DC rotor leakage inductance referred to the stator [H] (machine file ``Llr``).
    ladder : LadderParams, optional
        Fitted bar ladder (default: the stored fit for the default bar).
    rotor : DeepBarRotorParams, optional
        Bar shares of ``Rr`` and ``Llr``.
    alpha : float
        Cage resistivity temperature coefficient [1/K] (aluminium).
    T_ref : float
        Reference temperature of ``Rr_ref`` [degC].
    """

    def __init__(self, Rr_ref: float, Llr_ref: float, ladder: LadderParams | None = None,
                 rotor: DeepBarRotorParams | None = None, alpha: float | None = None,
                 T_ref: float = 20.0):
        from drive_core.im_params import ALPHA_ALUMINIUM

        for name, v in (("Rr_ref", Rr_ref), ("Llr_ref", Llr_ref)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"DeepBarRotor: {name} must be a finite number > 0, got {v!r}")
        self.ladder = ladder or LadderParams()
        self.rotor = rotor or DeepBarRotorParams()
        self.alpha = ALPHA_ALUMINIUM if alpha is None else float(alpha)
        self.T_ref = float(T_ref)
        self.Rr_ref = float(Rr_ref)
        self.Llr_ref = float(Llr_ref)
        self._R = [float(r) for r in self.ladder.resistances]
        self._L = [float(l) for l in self.ladder.inductances]
        self._T_lad = float(self.ladder.T_ref)
        self._R_arr = np.array(self._R, dtype=float)
        self._L_arr = np.array(self._L, dtype=float)
        R0, L0 = self._bar(0.0, 1.0)
        self._R0, self._L0 = R0, L0
        #: the compiled mapping's parameter vector (:data:`drive_plant.im_kernels.DEEP_BAR_FIELDS`)
        self.dbp = deep_bar_parameters(self)

    def _bar(self, f: float, kt: float) -> tuple[float, float]:
        """Ladder ``(R, L)`` per unit length at ``f`` [Hz] with resistances scaled by ``kt``
        (compiled: :func:`drive_plant.im_kernels.ladder_bar`)."""
        return ladder_bar(float(f), float(kt), self._R_arr, self._L_arr)

    def __call__(self, f_slip: float, theta_r: float | None = None) -> tuple[float, float]:
        """``(Rr [ohm], Llr [H])`` at the slip frequency ``f_slip`` [Hz] and ``theta_r`` [degC].

        ``theta_r`` None means ``T_ref``. The sign of ``f_slip`` (motoring/braking) does not
        matter.
        """
        if not math.isfinite(f_slip):
            raise InputError(f"DeepBarRotor: f_slip must be finite, got {f_slip!r}")
        theta = self.T_ref if theta_r is None else theta_r
        kt = 1.0 + self.alpha * (theta - self.T_ref)
        if not kt > 0.0 or not math.isfinite(kt):
            raise InputError(f"DeepBarRotor: rotor temperature {theta_r!r} degC is not physical")
        return deep_bar_rotor(float(f_slip), float(theta), self.dbp, self._R_arr, self._L_arr)


def rotor_parameters(f_slip: float, theta_r: float, Rr_ref: float, Llr_ref: float,
                     ladder: LadderParams | None = None, rotor: DeepBarRotorParams | None = None,
                     T_ref: float = 20.0) -> tuple[float, float]:
    """``(Rr [ohm], Llr [H])`` at ``f_slip`` [Hz] and rotor temperature ``theta_r`` [degC].

    Convenience wrapper of :class:`DeepBarRotor` (build the object once for repeated calls).
    """
    return DeepBarRotor(Rr_ref, Llr_ref, ladder, rotor, T_ref=T_ref)(f_slip, theta_r)


# ------------------------------------------------------------------ figure
def deep_bar_figure(out_png, bar: BoucherotBar | None = None, fit: LadderFit | None = None,
                    single: LadderFit | None = None):
    """Seed 000 Fig. 4: analytical vs ladder ``Rr(f)``, ``Lr(f)`` and the relative residual.

    Parameters
    ----------
    out_png : str or path
        Output file (PNG, matplotlib Agg backend).
    bar : BoucherotBar, optional
    fit, single : LadderFit, optional
        Three-section fit (default: refitted) and a single-section fit for comparison
        (default: fitted; pass ``False`` to omit).

    Returns
    -------
    LadderFit
        The three-section fit shown.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bar = bar or BoucherotBar()
    fit = fit or fit_ladder(bar)
    if single is None:
        single = fit_ladder(bar, sections=1)
    f = np.linspace(0.5, 100.0, 300)
    Ra, La = analytical_RL(f, bar)
    Rl, Ll = ladder_RL(fit.params, f)
    fig, ax = plt.subplots(3, 1, figsize=(6.4, 8.0), sharex=True)
    # the paper's units: ohm/cm -> uohm/cm, uH/cm
    ax[0].plot(f, Ra * 1e4, "k-", label="analytical (eq. 3)")
    ax[0].plot(f, Rl * 1e4, "r--", label=f"3-section ladder (residual {fit.residual:.1e})")
    ax[1].plot(f, La * 1e4, "k-")
    ax[1].plot(f, Ll * 1e4, "r--")
    if single:
        Rs1, Ls1 = ladder_RL(single.params, f)
        ax[0].plot(f, Rs1 * 1e4, "b:", label=f"1-section ladder (residual {single.residual:.1e})")
        ax[1].plot(f, Ls1 * 1e4, "b:")
        ax[2].plot(f, 100 * (Rs1 / Ra - 1), "b:", label="1-section Rr")
    ax[2].plot(f, 100 * (Rl / Ra - 1), "r-", label="3-section Rr")
    ax[2].plot(f, 100 * (Ll / La - 1), "m--", label="3-section Lr")
    ax[0].set_ylabel("Rr [µΩ/cm]")
    ax[1].set_ylabel("Lr [µH/cm]")
    ax[2].set_ylabel("ladder − analytical [%]")
    ax[2].set_xlabel("slip frequency [Hz]")
    ax[0].legend(fontsize=8)
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[0].set_title("Boucherot bar: analytical vs ladder (seed 000 Fig. 4)")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return fit
