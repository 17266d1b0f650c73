"""The nominal model's equations as residuals of the recorded signals (equation-error form).

Each equation ``c x' = g(measured)`` of the nominal plant gives a residual
``y = g_nom - c_nom x'`` evaluated on the *measured* states and inputs, so it is a
one-step-ahead prediction error of that state, scaled to the equation's physical unit
(V or N m), and nothing the controller did enters except through what was measured:

DC machine (seed 002, eqs. (1)-(2)), interval ``[t_k, t_k+1]`` / sample ``t_k``::

    E:  y_E = v - R i - L di/dt - Ke omega_m                                   [V]
    M:  y_M = Kt i - B omega_m - T_c sg(omega_m) - T_L - J domega_m/dt          [N m]

PMSM (seed 003, eq. (2) and the rig's pmsm.py, amplitude-invariant dq)::

    Ed: y_d = v_d - R i_d - Ld di_d/dt + omega_e Lq i_q - omega_e Psi_d(theta_e)        [V]
    Eq: y_q = v_q - R i_q - Lq di_q/dt - omega_e (Ld i_d + Psi_q(theta_e))              [V]
    M:  y_M = 3/2 p (Psi_d i_d + Psi_q i_q + (Ld - Lq) i_d i_q) + t_c(theta_m)
              - B omega_m - T_c sg - T_fe - T_L - J domega_m/dt                          [N m]
    Z:  y_Z = (i_a + i_b + i_c) / 3  (zero sequence of the three current sensors)        [A]

Discretisation: the electrical equations on the interval (``di/dt`` = difference over the
period, states at its midpoint, the period's average voltage, the speed from the angle
difference, which is exactly the period's mean speed); the mechanical one centred on the
sample (second difference of the angle). A missing effect with parameters ``theta`` adds
``Phi theta`` to ``y`` (effects.py); ``y - Phi theta`` is the updated model's residual.

Noise: the second difference of a quantised angle is very noisy, so every equation is
passed, target and regressors alike, through the same zero-phase low-pass (4th-order
Butterworth, forward-backward; a state-variable filter): being linear and time-invariant it
commutes with the linear-in-parameters model, so the least-squares parameters stay those of
the unfiltered equation while the noise above the band drops out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, sosfiltfilt

from .signals import DriveSignals, NominalModel

# speeds below this are "at rest" for the mechanical equation (static friction unknown), at
# most: a slow recording scales it down (rest_speed)
OMEGA_REST = 1.5


def rest_speed(w_s: np.ndarray, sig) -> float:
    """Speed [rad/s] below which the shaft counts as at rest (static friction unknown there).

    :data:`OMEGA_REST` for the rig's runs; a recording that runs slowly (a hobby BLDC at
    0.03-0.1 rev/s, a linear axis in m/s) scales it to a tenth of its own typical running
    speed (the median of ``|omega|`` where it is moving at all), so that its slow motion,
    where cogging and Coulomb friction show best, is not masked away; never below the speed
    resolution of the angle (one encoder count per 20 ms, when the angle is measured).
    """
    aw = np.abs(w_s)
    top = float(np.percentile(aw, 99)) if len(aw) else 0.0
    if top <= 0:
        return OMEGA_REST
    moving = aw[aw > 0.02 * top]
    typical = float(np.median(moving)) if len(moving) else top
    floor = 0.0
    if sig.position_measured:
        steps = np.abs(np.diff(sig.theta_m))
        steps = steps[steps > 0]
        if len(steps):
            floor = float(np.min(steps)) / 0.02     # one count (the smallest step) per 20 ms
    return float(min(OMEGA_REST, max(0.1 * typical, floor)))


@dataclass
class Equation:
    """One residual equation.

    Attributes
    ----------
    name : str
        ``E`` (DC), ``Ed``, ``Eq``, ``M``, ``Z``.
    y : ndarray
        Unfiltered residual of the nominal model, per sample [unit].
    unit : str
    signal : str
        The measured signal whose prediction error it is (``ia``, ``id``, ``iq``, ``theta_m``, ``i0``).
    order : int
        1: the residual integrates once into the signal (currents), 2: twice (angle), 0: is it.
    coef : float
        Nominal derivative coefficient (L or J) [H or kg m^2].
    deriv_param : str or None
        Name of the parameter that corrects ``coef`` (its regressor is the derivative).
    mask : ndarray of bool
        Samples usable for fitting.
    f_cut : float
        Low-pass of the state-variable filter [Hz].
    """

    name: str
    y: np.ndarray
    unit: str
    signal: str
    order: int
    coef: float
    deriv_param: str | None
    mask: np.ndarray
    f_cut: float
    yf: np.ndarray | None = None

    def filt(self, x: np.ndarray, dt: float) -> np.ndarray:
        return lowpass(x, self.f_cut, dt)


def current_sigma(spec) -> float:
    """Standard deviation of a current reading about the true current [A]: sensor noise and
    the ADC's quantisation ``q / sqrt 12``, ``q = 2 adc_range / 2^adc_bits`` (nominal sensors)."""
    sn = spec.sensors
    q = 2.0 * sn.adc_range / 2.0 ** sn.adc_bits
    return float(np.sqrt(sn.current_noise ** 2 + q * q / 12.0))


def lowpass(x: np.ndarray, f_cut: float, dt: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass along axis 0 (forward-backward)."""
    fs = 1.0 / dt
    wn = min(f_cut / (0.5 * fs), 0.95)
    sos = butter(2, wn, output="sos")
    return sosfiltfilt(sos, x, axis=0)


def _dilate(bad: np.ndarray, m: int) -> np.ndarray:
    if m <= 0 or not bad.any():
        return bad
    k = np.ones(2 * m + 1)
    return np.convolve(bad.astype(float), k, mode="same") > 0


@dataclass
class Context:
    """Everything the effect regressors need: signals, nominal model, derived arrays."""

    sig: DriveSignals
    model: NominalModel
    eqs: dict = field(default_factory=dict)
    a: dict = field(default_factory=dict)     # derived arrays by name

    @property
    def spec(self):
        return self.model.spec

    @property
    def P(self):
        return self.model.spec.parameters

    @property
    def T_rated(self) -> float:
        r = self.spec.rated.T
        if r:
            return float(r)
        return float(np.percentile(np.abs(self.a["T_e"]), 99)) or 1.0


def _mid(x: np.ndarray) -> np.ndarray:
    return np.concatenate([0.5 * (x[1:] + x[:-1]), x[-1:]])


def _diff(x: np.ndarray, dt: float) -> np.ndarray:
    d = np.diff(x) / dt
    return np.concatenate([d, d[-1:]])


def motion_signals(sig: DriveSignals, a: dict) -> float:
    """The speed and acceleration signals every residual equation uses, into ``a``:
    ``w_int`` (mean speed over each period), ``w_c`` (centred speed), ``acc``, ``w_s``
    (smooth speed for nonlinear terms), ``theta``, ``t``; from the angle when it was
    measured, else from the speed. Returns the electrical band ``f_e`` [Hz]."""
    dt = sig.dt
    th = sig.theta_m
    if sig.position_measured:
        # mean speed over [t_k, t_k+1] from the angle difference; one encoder count per
        # period is a speed step of 2 pi/(cpr dt) (15 rad/s here), which the back-EMF would
        # turn into volts of noise: smoothed by a zero-phase 500 Hz low-pass, far above the
        # mechanical bandwidth and the slot-order ripple of the rig's runs
        w_int = lowpass(_diff(th, dt), min(500.0, 0.2 / dt), dt)
        w_c = np.gradient(th, dt)                               # centred at t_k
        acc = np.concatenate([[0.0], (th[2:] - 2 * th[1:-1] + th[:-2]) / dt ** 2, [0.0]])
    else:
        w_int = _mid(sig.omega_m)
        w_c = sig.omega_m
        acc = np.gradient(sig.omega_m, dt)
    w_s = lowpass(w_c, 200.0 if dt < 1e-3 else 0.2 / dt, dt)   # smooth speed for nonlinear terms
    a.update(w_int=w_int, w_c=w_c, acc=acc, w_s=w_s, theta=th, t=sig.t)
    return min(200.0, 0.1 / dt)


def build(sig: DriveSignals, model: NominalModel) -> Context:
    """Residual equations of ``model`` on ``sig`` (module docstring; the induction machine:
    :func:`drive_diagnosis.im_equations.build_im`)."""
    if sig.machine == "induction":
        from .im_equations import build_im
        return build_im(sig, model)
    ctx = Context(sig, model)
    dt, n = sig.dt, sig.n
    a = ctx.a
    f_m = min(150.0, 0.1 / dt)
    f_e = motion_signals(sig, a)
    w_int, w_c, acc, w_s, th = a["w_int"], a["w_c"], a["acc"], a["w_s"], a["theta"]
    edge = max(int(round(2.0 / (f_m * dt))), 5)
    valid = np.ones(n, bool)
    valid[:edge] = valid[-edge:] = False
    if sig.in_gap is not None:
        valid &= ~_dilate(sig.in_gap, 2)      # interpolated across a gap: never fitted
    omega_rest = rest_speed(w_s, sig)
    a["omega_rest"] = omega_rest
    moving = _dilate(np.abs(w_s) < omega_rest, edge)
    m_mask = valid & ~moving
    e_mask = valid.copy()
    T_L = sig.T_L
    P = ctx.P
    if sig.machine == "dc":
        i = sig.i_a
        i_m, di = _mid(i), _diff(i, dt)
        a.update(i=i, i_m=i_m, di=di, sg=np.sign(w_s))
        T_e = P.Kt * i
        a["T_e"] = T_e
        y_m = T_e - P.B * w_c - P.T_coulomb * np.sign(w_s) - T_L - P.J * acc
        ctx.eqs["M"] = Equation("M", y_m, "N m", "theta_m", 2, P.J, "dJ", m_mask, f_m)
        if sig.has_voltage:
            R_w = P.R
            if P.thermal:
                # the nominal model's winding network (DCMachineParams C_w, G_wa) driven by the
                # measured current: the plant's resistance of each period
                from drive_plant.plant_kernels import motor_parameters, winding_response
                pm = motor_parameters(P, model.thermal_speedup)
                R_w = P.R * (1.0 + P.alpha_w * winding_response(np.ascontiguousarray(i, dtype=float), dt, pm))
                a["R_w"] = R_w
            y_e = sig.v - R_w * i_m - P.L * di - P.Ke * w_int
            ctx.eqs["E"] = Equation("E", y_e, "V", "ia", 1, P.L, "dL", e_mask, f_e)
    else:
        ex = model.extras
        p = P.p
        i_d, i_q = sig.i_d, sig.i_q
        the = p * th
        the_mid = p * _mid(th)
        th_p = ex.thermal
        s_T = (1.0 + th_p.alpha_pm * (sig.temp_rotor - th_p.T_ref)) if sig.temp_rotor is not None else np.ones(n)
        R_T = None if P.R is None else P.R * ((1.0 + th_p.alpha_cu * (sig.temp_stator - th_p.T_ref))
                                               if sig.temp_stator is not None else np.ones(n))
        emf = ex.flux.emf_coefficients(P.psi_pm)

        def Psi(th_e):
            Pd = emf.Psi_d6 * np.sin(6 * th_e) + emf.Psi_d12 * np.sin(12 * th_e)
            Pq = emf.Psi_q0 + emf.Psi_q6 * np.cos(6 * th_e) + emf.Psi_q12 * np.cos(12 * th_e)
            return Pd, Pq
        Pd_k, Pq_k = Psi(the)
        Pd_m, Pq_m = Psi(the_mid)
        we_int = p * w_int
        id_m, iq_m = _mid(i_d), _mid(i_q)
        did, diq = _diff(i_d, dt), _diff(i_q, dt)
        sg = np.tanh(w_s / 0.01)
        a.update(i_d=i_d, i_q=i_q, id_m=id_m, iq_m=iq_m, did=did, diq=diq, the=the, the_mid=the_mid,
                 we_int=we_int, sg=sg, s_T=s_T)
        # Ld, Lq unknown (a mechanical-only sidecar): no reluctance torque known to the model
        dL = (P.Ld - P.Lq) if P.Ld is not None and P.Lq is not None else 0.0
        T_e = 1.5 * p * s_T * (Pd_k * i_d + Pq_k * i_q) + 1.5 * p * dL * i_d * i_q
        a["T_e"] = T_e
        tc = np.zeros(n)
        if P.Ns is not None:
            for k, ca, cb in ex.cogging.terms(P.Ns, p):
                tc += ca * np.cos(k * th) + cb * np.sin(k * th)
        tc *= s_T ** 2
        T_fe = s_T ** 2 * (th_p.k_h * p * sg + th_p.k_e * p * p * w_c)
        y_m = T_e + tc - P.B * w_c - P.T_coulomb * sg - T_fe - T_L - P.J * acc
        ctx.eqs["M"] = Equation("M", y_m, "N m", "theta_m", 2, P.J, "dJ", m_mask, f_m)
        if sig.has_voltage:
            sm = _mid(s_T)
            Rm = _mid(R_T)
            y_d = sig.v_d - Rm * id_m - P.Ld * did + we_int * P.Lq * iq_m - we_int * sm * Pd_m
            y_q = sig.v_q - Rm * iq_m - P.Lq * diq - we_int * (P.Ld * id_m + sm * Pq_m)
            ctx.eqs["Ed"] = Equation("Ed", y_d, "V", "id", 1, P.Ld, "dLd", e_mask, f_e)
            ctx.eqs["Eq"] = Equation("Eq", y_q, "V", "iq", 1, P.Lq, "dLq", e_mask, f_e)
            if sig.i_abc is not None:
                # the phase currents about a common sensor offset (the median zero sequence:
                # the true currents sum to zero), whose signs the dead-time error follows
                a["i_sign"] = sig.i_abc - float(np.median(sig.i_abc.sum(axis=1) / 3.0))
        if sig.i_abc is not None:
            y_z = sig.i_abc.sum(axis=1) / 3.0
            ctx.eqs["Z"] = Equation("Z", y_z, "A", "i0", 0, 1.0, None, valid.copy(), f_e)
    for eq in ctx.eqs.values():
        eq.yf = eq.filt(eq.y, dt)
    return ctx
