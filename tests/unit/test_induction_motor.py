"""Unit tests of the induction-machine plant core (drive_plant.induction_motor) and of the
rig's AEG eAM 90SY 4Ex-class parameter set (machines/aeg_eam90sy4.yaml)."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import ThermalParams
from drive_core.machines import load_machine
from drive_plant.deep_bar import DeepBarRotor
from drive_plant.induction_motor import InductionMotor, default_substeps, steady_state
from drive_plant.thermal import ThermalNetwork, iron_losses

W_S = 2.0 * math.pi * 50.0
V_PEAK = math.sqrt(2.0) * 400.0 / math.sqrt(3.0)      # 400 V star: 230.9 V rms phase
W_RATED = 1420.0 * 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def spec():
    return load_machine("aeg_eam90sy4")


@pytest.fixture(scope="module")
def par(spec):
    return spec.parameters


def circuit_torque(p, V, ws, wm, Rs=None, Rr=None, Llr=None):
    """Independent textbook T circuit (rms phasors): T = 3 p/ws |I_r'|^2 Rr/s."""
    Rs = p.Rs if Rs is None else Rs
    Rr = p.Rr if Rr is None else Rr
    Llr = p.Llr if Llr is None else Llr
    s = (ws - p.p * wm) / ws
    Vr = V / math.sqrt(2.0)
    Zm = 1j * ws * p.Lm
    Zr = Rr / s + 1j * ws * Llr
    Z = Rs + 1j * ws * p.Lls + Zm * Zr / (Zm + Zr)
    I1 = Vr / Z
    I2 = I1 * Zm / (Zm + Zr)
    return 3.0 * p.p / ws * abs(I2) ** 2 * Rr / s, abs(I1)


def avg_voltage(V, w, t0, dt):
    """Average of V e^{j w t} over [t0, t0 + dt] (what an average inverter model applies)."""
    z = V * (cmath.exp(1j * w * (t0 + dt)) - cmath.exp(1j * w * t0)) / (1j * w * dt)
    return z.real, z.imag


# ------------------------------------------------------------- parameter set
def test_rated_point_consistent(spec, par):
    """Hot rated point (thermal steady state + deep-bar rotor at the slip frequency) against
    the nameplate: 6.7 N m shaft at 1420 r/min, ~2.5 A, power factor and efficiency class."""
    th = ThermalParams()
    net = ThermalNetwork(th, par.Rs, par.Rr)
    db = DeepBarRotor(par.Rr, par.Llr)
    s = (W_S - par.p * W_RATED) / W_S
    ts = tr = 20.0
    for _ in range(40):
        Rs = par.Rs * (1 + th.alpha_s * (ts - 20.0))
        Rr, Llr = db(s * 50.0, tr)
        ss = steady_state(par, V_PEAK, W_S, W_RATED, Rs=Rs, Rr=Rr, Llr=Llr)
        u = net.inputs(abs(ss.I_s) ** 2, abs(ss.I_r) ** 2, W_S, s * W_S, W_RATED)
        ts, tr = net.steady_state(u)
    T_fric = par.B * W_RATED + par.T_coulomb
    T_shaft = ss.T_e - T_fric
    P_out = T_shaft * W_RATED
    P_fe = sum(iron_losses(th, W_S, s * W_S))
    eta = P_out / (ss.P_in + P_fe)
    I_rms = abs(ss.I_s) / math.sqrt(2.0)
    assert T_shaft == pytest.approx(spec.rated.T, rel=0.01)
    assert P_out == pytest.approx(1000.0, rel=0.02)
    assert I_rms == pytest.approx(spec.rated.I, rel=0.05)
    assert 0.72 < ss.power_factor < 0.80
    assert 0.75 < eta < 0.80
    assert 60.0 < ts - th.T_ambient < 80.0            # class-B machine, hot rated point
    # power balance of the circuit: P_in = Cu_s + Cu_r + T_e omega_m
    assert ss.P_in == pytest.approx(ss.P_cu_s + ss.P_cu_r + ss.P_mech, rel=1e-9)
    # the speed at which the hot machine gives 6.7 N m on the shaft is 1420 r/min
    def shaft(wm):
        return steady_state(par, V_PEAK, W_S, wm, Rs=Rs, Rr=Rr, Llr=Llr).T_e - par.B * wm - par.T_coulomb
    w_at_rated = brentq(lambda w: shaft(w) - spec.rated.T, 140.0, 157.0)
    assert w_at_rated * 60 / (2 * math.pi) == pytest.approx(1420.0, abs=3.0)
    assert spec.rated.omega == pytest.approx(W_RATED, rel=1e-6)
    # and the independent circuit agrees with steady_state()
    T_c, I_c = circuit_torque(par, V_PEAK, W_S, W_RATED, Rs, Rr, Llr)
    assert ss.T_e == pytest.approx(T_c, rel=1e-12) and I_rms == pytest.approx(I_c, rel=1e-12)


# ---------------------------------------------------------------- derivatives
@pytest.mark.parametrize("friction", [False, True])
def test_derivatives_match_finite_differences(par, friction):
    p = par if friction else par.replace(T_coulomb=0.0, T_static=0.0)
    rng = np.random.default_rng(3)
    h = 1e-7

    def fd(x0, v, tl, kw, h):
        m = InductionMotor(p, x0[0:2], x0[2:4], x0[4], x0[5])
        m.advance(h, v[0], v[1], tl, **kw)
        return np.subtract(m.state, x0) / h

    for _ in range(15):
        x0 = tuple(rng.uniform(-1.0, 1.0, 4)) + (rng.uniform(20.0, 160.0) * rng.choice([-1, 1]),
                                                 rng.uniform(-5, 5))
        v = tuple(rng.uniform(-300, 300, 2))
        tl = rng.uniform(-5, 5)
        kw = {"Rs": rng.uniform(7, 10), "Rr": rng.uniform(4, 8), "Llr": rng.uniform(0.015, 0.03)}
        d = InductionMotor(p).derivatives(x0, v[0], v[1], tl, **kw)
        rich = 2.0 * fd(x0, v, tl, kw, h / 2) - fd(x0, v, tl, kw, h)
        for a, b in zip(d, rich):
            assert a == pytest.approx(b, rel=1e-6, abs=1e-5)


def test_torque_is_flux_cross_current_and_consistent_forms(par):
    rng = np.random.default_rng(5)
    m = InductionMotor(par)
    for _ in range(10):
        x = tuple(rng.uniform(-1, 1, 4)) + (0.0, 0.0)
        isa, isb, ira, irb = m.currents(x)
        # flux-current relations
        assert x[0] == pytest.approx(par.Ls * isa + par.Lm * ira, rel=1e-12)
        assert x[3] == pytest.approx(par.Lm * isb + par.Lr * irb, rel=1e-12)
        Te = m.electromagnetic_torque(x)
        # equivalent forms: 3/2 p Lm (i_r x i_s) and 3/2 p Lm/Lr (psi_r x i_s)
        assert Te == pytest.approx(1.5 * par.p * par.Lm * (ira * isb - irb * isa), rel=1e-9)
        assert Te == pytest.approx(1.5 * par.p * par.Lm / par.Lr * (x[2] * isb - x[3] * isa), rel=1e-9)


# -------------------------------------------------------------- steady state
@pytest.mark.parametrize("slip", [0.01, 0.0533, 0.15, 0.4, 1.0, -0.05])
def test_steady_state_matches_equivalent_circuit(par, slip):
    """Torque-slip curve: the dq model at constant speed settles on the T circuit (< 1 %)."""
    p = par.replace(J=1.0e6, B=0.0, T_coulomb=0.0, T_static=0.0)   # speed held by inertia
    wm = (1.0 - slip) * W_S / p.p
    ss = steady_state(p, V_PEAK, W_S, wm)
    m = InductionMotor(p, (ss.Psi_s.real, ss.Psi_s.imag), (ss.Psi_r.real, ss.Psi_r.imag), wm)
    dt = 1e-4
    n = default_substeps(p, dt)
    T = []
    I = []
    for k in range(3000):                                        # 0.3 s
        va, vb = avg_voltage(V_PEAK, W_S, k * dt, dt)
        m.advance(dt, va, vb, 0.0, substeps=n)
        if k >= 2000:
            T.append(m.electromagnetic_torque())
            isa, isb, _, _ = m.currents()
            I.append(math.hypot(isa, isb))
    T_c, I_c = circuit_torque(p, V_PEAK, W_S, wm)
    assert np.mean(T) == pytest.approx(T_c, rel=0.01, abs=0.01)
    assert np.mean(I) / math.sqrt(2.0) == pytest.approx(I_c, rel=0.01)
    assert np.ptp(T) < 0.01 * max(abs(T_c), 1.0)                 # no transient left
    assert m.omega_m == pytest.approx(wm, abs=1e-4)


def test_no_load_speed_is_synchronous_minus_friction_slip(par):
    """Direct-on-line start, no load: the speed settles where T_e(s) = B omega + T_c."""
    m = InductionMotor(par)
    dt = 1e-4
    n = default_substeps(par, dt)
    for k in range(15000):                                       # 1.5 s
        va, vb = avg_voltage(V_PEAK, W_S, k * dt, dt)
        m.advance(dt, va, vb, 0.0, substeps=n)
    w_sync = W_S / par.p
    w0 = brentq(lambda w: steady_state(par, V_PEAK, W_S, w).T_e - par.B * w - par.T_coulomb,
                0.9 * w_sync, w_sync)
    assert w_sync - w0 > 0.05                                    # the friction slip is real
    assert m.omega_m == pytest.approx(w0, abs=0.005)
    assert m.n_events == 1                                       # one breakaway, no chatter


def test_energy_balance(par):
    """Input energy = magnetic + kinetic + Joule + friction + load work (DOL start, loaded)."""
    m = InductionMotor(par)
    dt = 2e-5
    T_L = 2.0
    J = par.J
    W0 = m.magnetic_energy() + 0.5 * J * m.omega_m ** 2
    E_in = E_loss = 0.0

    def powers(v):
        isa, isb, ira, irb = m.currents()
        w = m.omega_m
        Tf = m.friction_torque(w, 0.0) if w != 0.0 else 0.0
        p_in = 1.5 * (v[0] * isa + v[1] * isb)
        p_loss = (1.5 * (par.Rs * (isa ** 2 + isb ** 2) + par.Rr * (ira ** 2 + irb ** 2))
                  + (par.B * w + Tf + T_L) * w)
        return p_in, p_loss

    for k in range(15000):                                       # 0.3 s
        v = avg_voltage(V_PEAK, W_S, k * dt, dt)
        a0, b0 = powers(v)
        m.advance(dt, v[0], v[1], T_L)
        a1, b1 = powers(v)
        E_in += 0.5 * (a0 + a1) * dt
        E_loss += 0.5 * (b0 + b1) * dt
    W1 = m.magnetic_energy() + 0.5 * J * m.omega_m ** 2
    assert m.omega_m > 100.0
    assert E_in > 100.0
    assert abs(E_in - (W1 - W0) - E_loss) < 2e-4 * E_in


def test_sticks_at_rest_below_breakaway_and_breaks_away_above(par):
    """Static friction (seed 000 Fig. 1): a standstill torque below T_static keeps the shaft
    exactly at rest; above it, the shaft breaks away."""
    w5 = 2.0 * math.pi * 5.0
    T_unit = steady_state(par, 1.0, w5, 0.0).T_e                 # T ~ V^2 at standstill
    dt = 1e-4
    for T_target, moves in ((0.5 * par.T_static, False), (1.6 * par.T_static, True)):
        V = math.sqrt(T_target / T_unit)
        m = InductionMotor(par)
        stuck_all = True
        T_max = 0.0
        for k in range(6000):                                    # 0.6 s: flux settles
            va, vb = avg_voltage(V, w5, k * dt, dt)
            m.advance(dt, va, vb, 0.0)
            T_max = max(T_max, abs(m.electromagnetic_torque()))
            if m.omega_m != 0.0:
                stuck_all = False
        if moves:
            assert m.omega_m > 0.0 and m.theta_m > 0.0
        else:
            assert m.electromagnetic_torque() == pytest.approx(T_target, rel=0.05)
            assert T_max < par.T_static                          # below breakaway throughout
            assert stuck_all and m.omega_m == 0.0 and m.theta_m == 0.0
    # a passive load torque below breakaway does not turn the shaft backwards
    m = InductionMotor(par)
    m.advance(0.1, 0.0, 0.0, 0.9 * par.T_static, substeps=50)
    assert m.omega_m == 0.0
    assert m.derivatives(m.state, 0.0, 0.0, 0.9 * par.T_static)[4] == 0.0
    m.advance(0.1, 0.0, 0.0, 1.1 * par.T_static, substeps=50)
    assert m.omega_m < 0.0


def test_coasting_down_stops_exactly_and_stays(par):
    m = InductionMotor(par, omega_m=5.0)
    for _ in range(200):
        m.advance(1e-2, 0.0, 0.0, 0.0, substeps=4)
    assert m.omega_m == 0.0
    # stop time from the mechanics: J dw/dt = -B w - T_c  =>  t = J/B ln(1 + B w0 / T_c)
    m = InductionMotor(par, omega_m=5.0)
    t_stop = par.J / par.B * math.log(1 + par.B * 5.0 / par.T_coulomb)
    m.advance(t_stop * 0.999, 0.0, 0.0, 0.0, substeps=200)
    assert m.omega_m > 0.0
    m.advance(t_stop * 0.002, 0.0, 0.0, 0.0, substeps=4)
    assert m.omega_m == 0.0


def test_leakage_change_keeps_flux_continuous(par):
    m = InductionMotor(par, (0.5, 0.2), (0.45, 0.25), 100.0)
    x0 = m.state
    i0 = m.currents(Llr=par.Llr)
    i1 = m.currents(Llr=0.7 * par.Llr)
    assert i0 != pytest.approx(i1)
    m.advance(1e-9, 0.0, 0.0, 0.0, Llr=0.7 * par.Llr, Rr=1.5 * par.Rr)
    assert m.state[:4] == pytest.approx(x0[:4], abs=1e-6)
    assert m.Llr == 0.7 * par.Llr


def test_stribeck_friction_is_continuous(par):
    m = InductionMotor(par, omega_stribeck=1.0)
    assert m.friction_torque(1e-9, 0.0) == pytest.approx(par.T_static, rel=1e-6)
    assert m.friction_torque(-50.0, 0.0) == pytest.approx(-par.T_coulomb, rel=1e-6)
    assert m.friction_torque(0.0, 0.1) == 0.1                    # stuck: balances T_d


def test_bad_inputs_raise(par):
    m = InductionMotor(par)
    with pytest.raises(InputError, match="v_alpha"):
        m.advance(1e-4, float("nan"), 0.0)
    with pytest.raises(InputError, match="Rs"):
        m.advance(1e-4, 0.0, 0.0, Rs=-1.0)
    with pytest.raises(InputError, match="dt"):
        m.advance(0.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match="omega_m"):
        InductionMotor(par, omega_m=float("inf"))
    with pytest.raises(ParameterError):
        InductionMotor(load_machine("festo_emms_as_70").parameters)
