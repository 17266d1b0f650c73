"""Autonomous identification of the induction motor's T-equivalent circuit (seed 001, §9.2.2, Fig. 9-8).

The drive identifies its own motor with three standstill/no-load tests run through its
inverter (seed 001, §9.2.2: "the classical no-load test, locked-rotor test and electrical
quantity measurement test give the parameters of Figure 9-7"; "to measure the stator
resistance, the inverter is operated as a chopper"):

1. **DC (chopper) test**: a DC voltage on the phase pair b-c (phase a open; the vector
   ``v_beta = V_k``) at two levels; once the current has settled
   ``R_s = (u_bc,2 - u_bc,1) / (2 (i_b,2 - i_b,1))``. The
   slope cancels any current-independent voltage error of the inverter (dead time and
   device drop are ``-sign(i) dv`` per leg: constant while the current keeps its sign).
   The DC and the single-phase test use the same pair, so every vector stays on the beta
   axis and the DC test's remanent flux makes no torque either.
2. **Single-phase locked-rotor test**: a voltage on one phase pair (b against c, phase a
   open). The pulsating field of a single phase produces no torque on a cage rotor at
   standstill (in the model ``T_e = 3/2 p psi_s x i_s = 0`` exactly, every vector on the
   beta axis), so the rotor stays at rest without a mechanical lock and both rotating
   components see slip 1: ``Z_lr = u_bc / (2 i_b) = R_s + j omega L_ls + j omega L_m ||
   (R_r + j omega L_lr)``. The test voltage is scaled automatically so that the current
   amplitude is ``I_locked`` (a probe period first).
3. **No-load test**: rated ``V/f`` ramped to the test frequency (rated), the shaft free, so
   it runs at synchronous speed less the friction slip (measured by the encoder). Then
   ``Z_nl ~ R_s + j omega (L_ls + L_m)``.

Each AC test samples ``n_per_period`` points per electrical period (seed 001 Fig. 9-8:
167, which is 10 kHz at 60 Hz) and computes the Fourier-series fundamentals of voltage and
current (coefficients ``a_1``, ``b_1``) over each period; the impedance is averaged over
``repeats`` periods (the seed repeats 120 times). Sample timing follows the rig
(architecture, lockstep): the current is sampled at ``t_k``, the voltage is the inverter's
average over ``(t_{k-1}, t_k)``, held over that interval, so its Fourier sum is referred to
the interval centre and multiplied by ``sinc(pi / N)``, the fundamental of the staircase
(:func:`fourier_fundamental`). What remains is the sampled current's alias of the
staircase's harmonics ``N +- 1`` (the current is sampled at the voltage steps): it biases
the no-load reactance by about ``-0.1 %`` at 167 samples and falls as ``1/N^2``.

From the three results :func:`circuit_from_tests` computes ``R_s, R_r, L_ls, L_lr, L_m``
(seed 001 Fig. 9-7, a cage motor without iron loss). The OCR'd seed text gives only the flow
chart, not its formulas; the reconstruction here is the standard one (IEEE Std 112,
method of the equivalent circuit): ``X_nl = Im Z_nl`` is ``X_ls + X_m`` (corrected for the
measured no-load slip); the locked-rotor impedance less ``R_s`` is inverted through the
magnetising branch to the rotor branch, with the leakage split ``L_ls = k L_lr``. The
machine file of the rig's motor implies ``k = 1`` (``Lls = Llr``), which is also IEEE 112's
split for design A/D motors; ``classical=True`` gives the textbook approximation that
neglects the magnetising branch in the locked-rotor test (``R_r = R_lr - R_s``,
``X_ls = X_lr = X_lr_total / 2``) for comparison.

The sequencer :class:`EquivalentCircuitIdentification` is a pure core with one
:meth:`~EquivalentCircuitIdentification.step` per sampling period: it takes the measured
phase currents, the applied phase voltages and the encoder angle and returns the phase
voltage references for the next period. A driver (tests, ``drive_rig.im_identification_figures``)
connects it to the motor and the inverter.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from drive_core.errors import InputError, ParameterError

SQRT3 = math.sqrt(3.0)
#: samples per electrical period of seed 001 Fig. 9-8
N_PER_PERIOD_SEED = 167
#: repeats averaged in seed 001 Fig. 9-8
REPEATS_SEED = 120


def fourier_fundamental(x, n_per_period: int, offset: float = 0.0, held: bool = False):
    """Fundamental phasor of each whole period of a uniformly sampled signal (seed 001 Fig. 9-8).

    Per period ``m`` the Fourier coefficients ``a_1 = 2/N sum x_k cos(2 pi (k + offset)/N)``,
    ``b_1 = 2/N sum x_k sin(...)`` give the peak phasor ``X_m = a_1 - j b_1`` with
    ``x(t) ~ Re(X_m exp(j omega t))``, ``t = 0`` at the first sample of the record.

    Parameters
    ----------
    x : array_like, real or complex
        Samples, a whole number of periods of ``n_per_period`` samples. A complex space
        vector ``x_alpha + j x_beta`` gives its positive-sequence fundamental
        (``1/N sum x_k exp(-j 2 pi (k + offset)/N)``).
    n_per_period : int
        Samples per period ``N`` (>= 3).
    offset : float
        Time of sample ``k`` in samples is ``k + offset`` (``-0.5`` for an average over the
        interval ending at sample ``k``).
    held : bool
        Each sample is the value of a piecewise-constant signal over its sampling interval
        (the inverter's average voltage, centred at ``k + offset``): the fundamental of that
        staircase is the discrete one times ``sinc(pi / N) = sin(pi/N) / (pi/N)``.

    Returns
    -------
    numpy.ndarray of complex
        One phasor per period [unit of ``x``, peak].
    """
    x = np.asarray(x)
    N = int(n_per_period)
    if N < 3:
        raise InputError(f"fourier_fundamental: n_per_period must be >= 3, got {n_per_period!r}")
    if x.ndim != 1 or x.size < N or x.size % N:
        raise InputError(f"fourier_fundamental: need a whole number of periods of {N} samples, "
                         f"got {x.size}")
    if not np.all(np.isfinite(x)):
        raise InputError("fourier_fundamental: non-finite sample")
    k = np.arange(N)
    phi = 2.0 * math.pi * (k + offset) / N
    blocks = x.reshape(-1, N)
    if np.iscomplexobj(x):
        X = blocks @ np.exp(-1j * phi) / N
    else:
        X = 2.0 * (blocks @ np.exp(-1j * phi)) / N
    if held:
        a = math.pi / N
        X = X * (math.sin(a) / a)
    return X


@dataclass(frozen=True)
class EquivalentCircuit:
    """T-equivalent circuit per phase (seed 001 Fig. 9-7), rotor referred to the stator.

    Attributes
    ----------
    Rs, Rr : float
        Stator and rotor resistance [ohm].
    Lls, Llr, Lm : float
        Stator and rotor leakage, magnetising inductance [H].
    """

    Rs: float
    Rr: float
    Lls: float
    Llr: float
    Lm: float

    def errors(self, truth) -> dict:
        """Relative error of each parameter against ``truth`` (anything with the same
        attribute names, e.g. :class:`drive_core.machines.InductionMachineParams`)."""
        return {k: getattr(self, k) / getattr(truth, k) - 1.0
                for k in ("Rs", "Rr", "Lls", "Llr", "Lm")}


def t_circuit_impedance(Rs: float, Rr: float, Lls: float, Llr: float, Lm: float,
                        omega: float, slip: float) -> complex:
    """Input impedance of the T circuit [ohm]: ``Rs + j w Lls + (j w Lm) || (Rr/s + j w Llr)``.

    The rotor branch is written as an admittance ``s / (Rr + j s w Llr)``, finite at ``s = 0``.
    """
    Yr = slip / complex(Rr, slip * omega * Llr)
    return complex(Rs, omega * Lls) + 1.0 / (1.0 / complex(0.0, omega * Lm) + Yr)


def circuit_from_tests(Rs: float, Z_nl: complex, omega_nl: float, slip_nl: float,
                       Z_lr: complex, omega_lr: float, leakage_ratio: float = 1.0,
                       classical: bool = False, iterations: int = 30) -> EquivalentCircuit:
    """Equivalent-circuit parameters from the DC, no-load and locked-rotor results (module docstring).

    Parameters
    ----------
    Rs : float
        Stator resistance from the DC test [ohm].
    Z_nl : complex
        No-load impedance per phase [ohm] at ``omega_nl`` [rad/s] and slip ``slip_nl`` [-].
    Z_lr : complex
        Locked-rotor (standstill, slip 1) impedance per phase [ohm] at ``omega_lr`` [rad/s].
    leakage_ratio : float
        ``k = L_ls / L_lr`` (1 for the rig's motor and IEEE 112 design A/D).
    classical : bool
        The textbook approximation (magnetising branch neglected at standstill, slip 0).
    iterations : int
        Fixed-point iterations between the two tests (exact inversion).

    Returns
    -------
    EquivalentCircuit
    """
    for name, v in (("Rs", Rs), ("omega_nl", omega_nl), ("omega_lr", omega_lr),
                    ("leakage_ratio", leakage_ratio)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"circuit_from_tests: {name} must be finite and > 0, got {v!r}")
    Z_nl, Z_lr = complex(Z_nl), complex(Z_lr)
    if not (cmath.isfinite(Z_nl) and cmath.isfinite(Z_lr)) or Z_nl.imag <= 0 or Z_lr.imag <= 0:
        raise InputError(f"circuit_from_tests: impedances must be inductive, got Z_nl = {Z_nl}, "
                         f"Z_lr = {Z_lr} ohm")
    k = float(leakage_ratio)
    L_nl = Z_nl.imag / omega_nl                       # Lls + Lm (slip 0)
    L_lr_total = Z_lr.imag / omega_lr                 # Lls + Llr (magnetising branch open)
    Lls = L_lr_total * k / (1.0 + k)
    Rr = Z_lr.real - Rs
    Lm = L_nl - Lls
    if classical:
        if Rr <= 0 or Lm <= 0:
            raise InputError(f"circuit_from_tests: inconsistent tests (R_lr - Rs = {Rr:g} ohm, "
                             f"X_nl/omega - L_ls = {Lm:g} H)")
        return EquivalentCircuit(Rs, Rr, Lls, Lls / k, Lm)
    w1, w2 = omega_lr, omega_nl
    for _ in range(int(iterations)):
        # locked rotor: invert through the magnetising branch, L_ls from the split
        def rotor_branch(lls):
            Z2 = Z_lr - complex(Rs, w1 * lls)
            return 1.0 / (1.0 / Z2 - 1.0 / complex(0.0, w1 * Lm))

        def f(lls):
            return rotor_branch(lls).imag / w1 - lls / k

        hi = 0.999 * L_lr_total
        if f(1e-9 * L_lr_total) * f(hi) > 0:
            raise InputError("circuit_from_tests: the locked-rotor impedance admits no leakage "
                             f"split {k:g} with L_m = {Lm:g} H")
        Lls_new = brentq(f, 1e-9 * L_lr_total, hi, xtol=1e-15, rtol=1e-13)
        Rr = rotor_branch(Lls_new).real
        Llr = Lls_new / k
        # no load: the magnetising inductance that reproduces X_nl at the measured slip

        def g(lm):
            return t_circuit_impedance(Rs, Rr, Lls_new, Llr, lm, w2, slip_nl).imag - Z_nl.imag

        Lm_new = brentq(g, 1e-3 * L_nl, 10.0 * L_nl, xtol=1e-15, rtol=1e-13)
        done = abs(Lm_new - Lm) <= 1e-12 * Lm and abs(Lls_new - Lls) <= 1e-12 * Lls
        Lm, Lls = Lm_new, Lls_new
        if done:
            break
    if Rr <= 0:
        raise InputError(f"circuit_from_tests: rotor resistance came out {Rr:g} ohm (<= 0)")
    return EquivalentCircuit(Rs, Rr, Lls, Lls / k, Lm)


@dataclass(frozen=True)
class IdentificationConfig:
    """Settings of the autonomous identification (seed 001 Fig. 9-8).

    Attributes
    ----------
    f_test : float
        Frequency of the no-load and locked-rotor tests [Hz] (rated).
    n_per_period : int
        Samples per period (seed: 167); the sampling period is ``1 / (f_test n_per_period)``.
    repeats : int
        Periods averaged per AC test (seed: 120).
    V_noload : float
        No-load phase voltage amplitude at ``f_test`` [V] (rated ``V/f``).
    I_locked : float
        Current amplitude aimed at in the locked-rotor test [A] (rated).
    V_dc_test : (float, float)
        The two DC-test voltage vectors ``v_beta`` [V] (``u_bc = sqrt(3) v_beta``).
    t_ramp : float
        V/f ramp from standstill to ``f_test`` [s].
    t_settle_noload : float
        Wait at ``f_test`` before recording [s].
    t_settle_locked : float
        Wait after the locked-rotor voltage is set [s]: the DC test's remanent flux decays
        with the standstill time constant (~0.15 s here); a decaying DC component leaks
        into the Fourier sums (-0.14 % on R_r after 0.3 s, -0.02 % after 1.2 s).
    dc_tolerance : float
        DC test: settled when the mean current over one ``t_dc_check`` window differs from
        the previous window's by less than this [A].
    t_dc_check, t_dc_record, t_dc_max : float
        DC settle check interval, averaging time and time-out per level [s].
    leakage_ratio : float
        ``L_ls / L_lr`` for :func:`circuit_from_tests`.
    f_locked : float, optional
        Frequency of the locked-rotor test [Hz] (default ``f_test``). A deep-bar rotor shows
        its AC resistance at the test frequency; IEEE 112 tests at about a quarter of rated
        frequency, nearer the running slip frequency. ``f_test / f_locked`` must be an
        integer (``n_per_period f_test / f_locked`` samples per locked-rotor period).
    """

    f_test: float = 50.0
    n_per_period: int = N_PER_PERIOD_SEED
    repeats: int = 20
    V_noload: float = 400.0 * math.sqrt(2.0 / 3.0)
    I_locked: float = 2.5 * math.sqrt(2.0)
    V_dc_test: tuple = (20.0, 40.0)
    t_ramp: float = 0.5
    t_settle_noload: float = 0.5
    t_settle_locked: float = 1.0
    dc_tolerance: float = 1e-3
    t_dc_check: float = 0.1
    t_dc_record: float = 0.05
    t_dc_max: float = 3.0
    leakage_ratio: float = 1.0
    f_locked: float | None = None

    def __post_init__(self):
        if self.f_locked is not None:
            fl = self.f_locked
            if isinstance(fl, bool) or not isinstance(fl, (int, float)) or not math.isfinite(fl) \
                    or not 0 < fl <= self.f_test:
                raise ParameterError(f"identification: f_locked must be in (0, f_test], got {fl!r}")
            ratio = self.f_test / fl
            if abs(ratio - round(ratio)) > 1e-9:
                raise ParameterError(f"identification: f_test / f_locked must be an integer (whole "
                                     f"samples per period), got {ratio:g}")
        for name in ("f_test", "V_noload", "I_locked", "t_ramp", "t_settle_noload",
                     "t_settle_locked", "dc_tolerance", "t_dc_check", "t_dc_record", "t_dc_max",
                     "leakage_ratio"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"identification: {name} must be finite and > 0, got {v!r}")
        for name in ("n_per_period", "repeats"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (3 if name == "n_per_period" else 1):
                raise ParameterError(f"identification: {name} must be an integer "
                                     f">= {3 if name == 'n_per_period' else 1}, got {v!r}")
        v = tuple(self.V_dc_test) if isinstance(self.V_dc_test, (tuple, list)) else ()
        if not (len(v) == 2 and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)
                and 0 < v[0] < v[1]):
            raise ParameterError(f"identification: V_dc_test must be two voltages 0 < V1 < V2, "
                                 f"got {self.V_dc_test!r}")

    @property
    def dt(self) -> float:
        """Sampling period ``1 / (f_test n_per_period)`` [s]."""
        return 1.0 / (self.f_test * self.n_per_period)


@dataclass(frozen=True)
class IdentificationResult:
    """What the three tests measured and the circuit computed from them.

    Attributes
    ----------
    circuit : EquivalentCircuit
        The identified parameters (exact inversion).
    classical : EquivalentCircuit
        The textbook approximation from the same measurements.
    R_dc : float
        Stator resistance from the DC slope [ohm].
    dc_points : tuple of (float, float)
        ``(u_bc, i_b)`` of the two DC levels [V, A].
    Z_nl, Z_lr : complex
        Mean impedances per phase [ohm].
    Z_nl_periods, Z_lr_periods : numpy.ndarray of complex
        Impedance of each recorded period [ohm].
    slip_nl : float
        No-load slip from the encoder [-].
    omega_m_nl : float
        Mean no-load speed from the encoder [rad/s].
    omega_m_lr_max : float
        Largest encoder speed during the locked-rotor record [rad/s] (0: the rotor stayed).
    V_locked : float
        Locked-rotor test voltage (beta-axis amplitude) [V].
    f_locked : float
        Locked-rotor test frequency [Hz].
    """

    circuit: EquivalentCircuit
    classical: EquivalentCircuit
    R_dc: float
    dc_points: tuple
    Z_nl: complex
    Z_lr: complex
    Z_nl_periods: np.ndarray
    Z_lr_periods: np.ndarray
    slip_nl: float
    omega_m_nl: float
    omega_m_lr_max: float
    V_locked: float
    f_locked: float


class EquivalentCircuitIdentification:
    """The identification sequence as a pure state machine (module docstring, Fig. 9-8).

    Phases, in this order (the rotor is at standstill until the no-load test):
    ``dc1``, ``dc2`` (chopper test), ``locked_probe``, ``locked_settle``, ``locked_record``
    (single-phase test), ``noload_ramp``, ``noload_settle``, ``noload_record``, ``done``.

    Parameters
    ----------
    p : int
        Pole pairs (the no-load slip from the encoder speed).
    config : IdentificationConfig
    """

    def __init__(self, p: int, config: IdentificationConfig | None = None):
        if isinstance(p, bool) or not isinstance(p, int) or p < 1:
            raise ParameterError(f"identification: p must be an integer >= 1, got {p!r}")
        self.p = p
        self.cfg = IdentificationConfig() if config is None else config
        if not isinstance(self.cfg, IdentificationConfig):
            raise ParameterError("identification: config must be an IdentificationConfig")
        c = self.cfg
        self.dt = c.dt
        self.N = c.n_per_period
        self.f_locked = c.f_test if c.f_locked is None else c.f_locked
        self.N_lr = round(c.n_per_period * c.f_test / self.f_locked)
        self.omega = 2.0 * math.pi * c.f_test
        self.phase = "dc1"
        self._n = 0                      # samples in the current phase
        self._theta = 0.0                # electrical angle of the AC references [rad]
        self._f = 0.0                    # present V/f frequency [Hz]
        self._dc_ref = None              # mean current of the last settle window [A]
        self._dc_acc: list = []
        self._dc_points: list = []
        self._v_rec: list = []
        self._i_rec: list = []
        self._th_rec: list = []
        self._V_lr = 0.1 * c.V_noload
        self._Z_nl = None
        self._slip = None
        self._w_nl = None
        self._dc_settled_at = None
        self._dc_win: list = []
        self._th_last = 0.0
        self._w_lr_max = 0.0
        self._Z_nl_periods = None
        self._Z_lr_periods = None
        self._result: IdentificationResult | None = None

    # ---------------------------------------------------------------- helpers
    def _n_of(self, t: float) -> int:
        return max(1, int(round(t / self.dt)))

    def _enter(self, phase: str) -> None:
        self.phase = phase
        self._n = 0
        self._v_rec, self._i_rec, self._th_rec = [], [], []

    @property
    def done(self) -> bool:
        """All three tests are finished (:meth:`result` is available)."""
        return self.phase == "done"

    def result(self) -> IdentificationResult:
        """The identified circuit; raises :class:`InputError` before :attr:`done`."""
        if self._result is None:
            raise InputError(f"identification: not finished (phase {self.phase!r})")
        return self._result

    def _ac_ref(self, V: float, f: float, single_phase: bool) -> tuple:
        """References for the next period at the interval centre, advancing the angle."""
        w = 2.0 * math.pi * f
        th = self._theta + 0.5 * w * self.dt
        self._theta += w * self.dt
        if single_phase:
            # beta-axis vector: u_bc = sqrt(3) v_beta, phase a open (v_a = 0)
            vb = V * math.cos(th)
            return (0.0, 0.5 * SQRT3 * vb, -0.5 * SQRT3 * vb)
        return (V * math.cos(th), V * math.cos(th - 2.0 * math.pi / 3.0),
                V * math.cos(th + 2.0 * math.pi / 3.0))

    def _impedances(self, single_phase: bool) -> np.ndarray:
        """Per-period impedances of the record: current ``j`` at ``t_j``, voltage ``j`` the
        average over ``(t_j, t_{j+1})`` (centred at ``j + 1/2``)."""
        N = self.N_lr if single_phase else self.N
        n = self.cfg.repeats * N
        v = np.asarray(self._v_rec[:n])
        i = np.asarray(self._i_rec[:n])
        if single_phase:
            U = fourier_fundamental(v[:, 1] - v[:, 2], N, offset=0.5, held=True)
            Ib = fourier_fundamental(i[:, 1], N)
            return U / (2.0 * Ib)
        vs = (2.0 * v[:, 0] - v[:, 1] - v[:, 2]) / 3.0 + 1j * (v[:, 1] - v[:, 2]) / SQRT3
        is_ = (2.0 * i[:, 0] - i[:, 1] - i[:, 2]) / 3.0 + 1j * (i[:, 1] - i[:, 2]) / SQRT3
        return (fourier_fundamental(vs, self.N, offset=0.5, held=True)
                / fourier_fundamental(is_, self.N))

    def _start_record(self, phase: str, i_abc, theta_m: float) -> None:
        """Begin a record at ``t_k`` (its time origin; the impedance, a ratio of phasors,
        does not depend on it, so the reference keeps its phase)."""
        self._enter(phase)
        self._i_rec.append(tuple(i_abc))
        self._th_rec.append(float(theta_m))

    def _record(self, i_abc, v_abc, theta_m: float) -> bool:
        """Add the period that ended at ``t_k``; True once ``repeats`` periods are in."""
        self._v_rec.append(tuple(v_abc))
        self._i_rec.append(tuple(i_abc))
        self._th_rec.append(float(theta_m))
        N = self.N_lr if self.phase.startswith("locked") else self.N
        return len(self._v_rec) >= self.cfg.repeats * N

    # ------------------------------------------------------------------- step
    def step(self, i_abc, v_abc, theta_m: float) -> tuple:
        """One sampling period.

        Parameters
        ----------
        i_abc : (float, float, float)
            Measured phase currents at ``t_k`` [A].
        v_abc : (float, float, float)
            Phase voltages applied on average over ``(t_{k-1}, t_k)`` [V] (the plant's
            ``phase_voltages``).
        theta_m : float
            Encoder angle at ``t_k`` [rad].

        Returns
        -------
        (float, float, float)
            Phase voltage references for ``(t_k, t_{k+1})`` [V] (zeros when done).
        """
        try:
            vals = tuple(float(x) for x in (*i_abc, *v_abc, theta_m))
        except (TypeError, ValueError):
            vals = ()
        if len(vals) != 7 or not all(math.isfinite(x) for x in vals):
            raise InputError(f"identification.step: need finite i_abc, v_abc (3 each) and theta_m, "
                             f"got {i_abc!r}, {v_abc!r}, {theta_m!r}")
        c = self.cfg
        self._n += 1
        ph = self.phase
        if ph in ("dc1", "dc2"):
            self._dc_step(i_abc, v_abc)
            if self.phase in ("dc1", "dc2"):
                V = c.V_dc_test[0 if self.phase == "dc1" else 1]
                return (0.0, 0.5 * SQRT3 * V, -0.5 * SQRT3 * V)   # v_beta = V on the pair b-c
            # -> the locked-rotor test at standstill, from this period on
            self._enter("locked_probe")
            self._theta = 0.0
            self._th_last = float(theta_m)
            return self._ac_ref(self._V_lr, self.f_locked, True)
        if ph in ("locked_probe", "locked_settle", "locked_record"):
            return self._locked_step(i_abc, v_abc, theta_m)
        if ph == "noload_ramp":
            t = self._n * self.dt
            self._f = c.f_test * min(1.0, t / c.t_ramp)
            if t >= c.t_ramp:
                self._enter("noload_settle")
            return self._ac_ref(c.V_noload * self._f / c.f_test, self._f, False)
        if ph == "noload_settle":
            if self._n >= self._n_of(c.t_settle_noload):
                self._start_record("noload_record", i_abc, theta_m)
            return self._ac_ref(c.V_noload, c.f_test, False)
        if ph == "noload_record":
            if self._record(i_abc, v_abc, theta_m):
                self._finish_noload()
                self._finish()
                self._enter("done")
                return (0.0, 0.0, 0.0)
            return self._ac_ref(c.V_noload, c.f_test, False)
        return (0.0, 0.0, 0.0)

    def _dc_step(self, i_abc, v_abc) -> None:
        """Chopper test: wait until the current settles, then average ``V`` and ``I``."""
        c = self.cfg
        i_b = float(i_abc[1])
        if self._dc_settled_at is None:
            self._dc_win.append(i_b)
            if len(self._dc_win) >= self._n_of(c.t_dc_check):
                mean = float(np.mean(self._dc_win))      # the mean over a window, not one noisy sample
                if self._dc_ref is not None and abs(mean - self._dc_ref) < c.dc_tolerance:
                    self._dc_settled_at = self._n
                    self._dc_acc = []
                self._dc_ref = mean
                self._dc_win = []
            if self._n * self.dt > c.t_dc_max:
                V = c.V_dc_test[0 if self.phase == "dc1" else 1]
                raise InputError(f"identification: DC test at {V:g} V did not settle in "
                                 f"{c.t_dc_max:g} s")
            return
        self._dc_acc.append((float(v_abc[1]) - float(v_abc[2]), i_b))     # (u_bc, i_b)
        if len(self._dc_acc) >= self._n_of(c.t_dc_record):
            self._dc_points.append(tuple(float(x) for x in np.mean(np.asarray(self._dc_acc), axis=0)))
            self._dc_settled_at = None
            self._dc_ref = None
            self._enter("dc2" if self.phase == "dc1" else "noload_ramp")
            self._theta = 0.0

    def _finish_noload(self) -> None:
        th = self._th_rec
        self._Z_nl_periods = self._impedances(False)
        self._Z_nl = complex(np.mean(self._Z_nl_periods))
        self._w_nl = (th[-1] - th[0]) / ((len(th) - 1) * self.dt)
        self._slip = 1.0 - self.p * self._w_nl / self.omega

    def _locked_step(self, i_abc, v_abc, theta_m) -> tuple:
        c = self.cfg
        self._w_lr_max = max(self._w_lr_max, abs(theta_m - self._th_last) / self.dt)
        self._th_last = float(theta_m)
        ph = self.phase
        if ph == "locked_probe":
            self._i_rec.append(tuple(i_abc))
            if len(self._i_rec) >= 3 * self.N_lr:
                # phase-b current amplitude over the last period; scale the voltage to I_locked
                ib = np.asarray(self._i_rec)[-self.N_lr:, 1]
                amp = abs(fourier_fundamental(ib, self.N_lr)[0]) * 2.0 / SQRT3    # |i_beta|
                if not amp > 0:
                    raise InputError("identification: no current in the locked-rotor probe")
                self._V_lr *= c.I_locked / amp
                self._enter("locked_settle")
        elif ph == "locked_settle":
            if self._n >= self._n_of(c.t_settle_locked):
                self._start_record("locked_record", i_abc, theta_m)
        elif self._record(i_abc, v_abc, theta_m):
            self._Z_lr_periods = self._impedances(True)
            self._enter("noload_ramp")
            self._theta = 0.0
            return (0.0, 0.0, 0.0)
        return self._ac_ref(self._V_lr, self.f_locked, True)

    def _finish(self) -> None:
        c = self.cfg
        Z_lr_periods = self._Z_lr_periods
        (U1, I1), (U2, I2) = self._dc_points
        if not abs(I2 - I1) > 0:
            raise InputError("identification: the two DC levels gave the same current")
        R_dc = 0.5 * (U2 - U1) / (I2 - I1)          # the line b-c is two phases in series
        Z_lr = complex(np.mean(Z_lr_periods))
        kw = dict(Rs=R_dc, Z_nl=self._Z_nl, omega_nl=self.omega, slip_nl=self._slip, Z_lr=Z_lr,
                  omega_lr=2.0 * math.pi * self.f_locked, leakage_ratio=c.leakage_ratio)
        self._result = IdentificationResult(
            circuit=circuit_from_tests(**kw), classical=circuit_from_tests(**kw, classical=True),
            R_dc=R_dc, dc_points=tuple(self._dc_points), Z_nl=self._Z_nl, Z_lr=Z_lr,
            Z_nl_periods=self._Z_nl_periods, Z_lr_periods=np.asarray(Z_lr_periods),
            slip_nl=self._slip, omega_m_nl=self._w_nl, omega_m_lr_max=self._w_lr_max,
            V_locked=self._V_lr, f_locked=self.f_locked)
