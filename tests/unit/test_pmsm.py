"""Unit tests of the PMSM plant core (seed 003): parameters, ODE, energy, cogging, EMF, heating."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import PMSMParams, load_machine
from drive_core.pmsm_params import (CoggingParams, FluxHarmonics, PMSMExtras, PMSMThermalParams,
                                    SaturationParams, cogging_base_order, grcar_pmac_extras,
                                    rated_current)
from drive_plant.pmsm import PMSMMotor, inv_park, park


@pytest.fixture(scope="module")
def spec():
    return load_machine("grcar_pmac")


@pytest.fixture(scope="module")
def P(spec):
    return spec.parameters


@pytest.fixture(scope="module")
def X():
    return grcar_pmac_extras()


def strong_extras(X):
    """Harmonics in all four flux-linkage terms and a larger cogging, to make them count."""
    return X.replace(flux=FluxHarmonics(psi_d6=0.002, psi_d12=-0.001, psi_q6=0.0015, psi_q12=0.0007),
                     cogging=CoggingParams(a1=0.5, b1=-0.2, a2=0.1, b2=0.15, a3=0.05))


# ------------------------------------------------------------ parameters

def test_machine_file_is_the_papers_table(spec, P):
    assert spec.machine == "pmsm" and isinstance(P, PMSMParams)
    assert (P.R, P.Ld, P.Lq, P.psi_pm, P.J, P.p, P.Ns) == (0.34, 0.002, 0.002, 0.0957, 0.0016, 4, 24)
    assert spec.rated.T == 9.5 and spec.converter.V_dc == 300.0 and spec.sensors.encoder_cpr == 4096
    # rated current from te = 3/2 p psi_pm iq
    assert rated_current(P, spec.rated) == pytest.approx(9.5 / (1.5 * 4 * 0.0957))
    assert spec.rated.I == pytest.approx(rated_current(P, spec.rated), abs=1e-3)
    # rated point inside the linear modulation range of the 300 V link
    w_e = P.p * spec.rated.omega
    I = spec.rated.I
    u = math.hypot(P.R * I + w_e * P.psi_pm, w_e * P.Lq * I)
    assert u < spec.converter.V_dc / math.sqrt(3.0)


def test_extras_paper_values_and_emf_map(P, X):
    c = X.flux.emf_coefficients(P.psi_pm)
    assert c.as_tuple() == pytest.approx((0.0, 0.0, 0.0957, 0.004, 0.002), abs=1e-15)
    f = FluxHarmonics(psi_d6=0.003, psi_d12=-0.001, psi_q6=0.0005, psi_q12=0.0002)
    c = f.emf_coefficients(0.1)
    back = FluxHarmonics.from_emf(c.Psi_d6, c.Psi_d12, c.Psi_q6, c.Psi_q12)
    for k in ("psi_d6", "psi_d12", "psi_q6", "psi_q12"):
        assert getattr(back, k) == pytest.approx(getattr(f, k), abs=1e-15)
    assert cogging_base_order(24, 4) == 24 and cogging_base_order(9, 3) == 18
    assert [k for k, _, _ in X.cogging.terms(24, 4)] == [24, 48]
    assert X.cogging.peak() <= 0.03 * 9.5 + 1e-12          # "up to 3 % of the nominal torque"


def test_extras_validation_names_the_key():
    with pytest.raises(ParameterError, match="alpha_pm"):
        PMSMThermalParams.from_mapping({"alpha_pm": 0.001}, "thermal")
    with pytest.raises(ParameterError, match="f_r"):
        PMSMThermalParams.from_mapping({"f_r": 1.5}, "thermal")
    with pytest.raises(ParameterError, match="C_s"):
        PMSMThermalParams.from_mapping({"C_s": 0.0}, "thermal")
    with pytest.raises(ParameterError, match="unknown"):
        PMSMExtras.from_mapping({"flux": {"psi_d5": 0.1}})
    with pytest.raises(ParameterError, match="not both"):
        PMSMExtras.from_mapping({"flux": {}, "flux_emf": {}})
    with pytest.raises(ParameterError, match="Ns"):
        CoggingParams(a1=0.1).terms(None, 4)


# ------------------------------------------------------------ ODE

@pytest.mark.parametrize("frame", ["dq", "ab"])
def test_derivatives_match_finite_differences_of_integrator(P, X, frame):
    rng = np.random.default_rng(3)
    Pq = P.replace(Lq=0.003)          # also the saliency term
    h = 1e-8
    for _ in range(10):
        x0 = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-300, 300),
              rng.uniform(-10, 10), rng.uniform(20, 120), rng.uniform(20, 150))
        u1, u2, tl = rng.uniform(-170, 170), rng.uniform(-170, 170), rng.uniform(-5, 5)
        m = PMSMMotor(Pq, strong_extras(X))
        d = m.derivatives(x0, u1, u2, tl, frame=frame)

        def fd(hh):
            mm = PMSMMotor(Pq, strong_extras(X))
            mm.set_state(*x0)
            mm.step(hh, u1, u2, tl, frame=frame, substeps=1)
            return np.subtract(mm.state, x0) / hh

        rich = 2.0 * fd(h / 2) - fd(h)
        for a, b in zip(d, rich):
            assert a == pytest.approx(b, rel=1e-5, abs=1e-4)


def test_torque_is_the_coenergy_derivative(P, X):
    """t_e = p dW'/dtheta_e at constant phase currents (independent of the EMF formula)."""
    Pq = P.replace(Lq=0.003)
    m = PMSMMotor(Pq, strong_extras(X), T_r=70.0)
    rng = np.random.default_rng(5)
    for _ in range(20):
        th, ia, ib = rng.uniform(-4, 4), rng.uniform(-20, 20), rng.uniform(-20, 20)

        def coenergy(the):
            i_d, i_q = park(the, ia, ib)
            fd, fq = m.flux_linkage(the)
            return 0.75 * (Pq.Ld * i_d ** 2 + Pq.Lq * i_q ** 2) + 1.5 * (fd * i_d + fq * i_q)

        h = 1e-5
        dW = (coenergy(th + h) - coenergy(th - h)) / (2 * h)
        i_d, i_q = park(th, ia, ib)
        assert m.electromagnetic_torque(i_d, i_q, th) == pytest.approx(Pq.p * dW, rel=1e-7, abs=1e-8)


SATURATED = SaturationParams(i_sat_d=8.0, i_sat_q=6.0)


@pytest.mark.parametrize("sat", [None, SATURATED], ids=["linear", "saturated"])
def test_energy_balance_with_harmonics_cogging_and_heating(P, X, sat):
    """3/2 u.i = copper + d/dt(W_mag + E_kin + W_c) + friction + iron + load (+ thermal flux term);
    with saturation W_mag is the atan flux map's energy (pmsm.py docstring)."""
    ex = strong_extras(X) if sat is None else strong_extras(X).replace(saturation=sat)
    m = PMSMMotor(P.replace(Lq=0.0025), ex, omega_m=80.0, i_q=5.0,
                  T_s=90.0, T_r=60.0)
    m.R_series = 0.05
    dt, n = 2e-5, 2500
    u_d, u_q, T_L = -8.0, 45.0, 1.5

    def flows(mm):
        pt = mm.power_terms(u_d, u_q, T_L)
        lhs = pt.p_in - pt.p_cu - pt.p_T
        rhs_rate = pt.p_friction + pt.p_fe + pt.p_load - pt.p_Tc
        return lhs, rhs_rate

    def stored(mm):
        return mm.magnetic_energy() + 0.5 * mm.params.J * mm.omega_m ** 2 + mm.cogging_energy()

    E0 = stored(m)
    f_prev = flows(m)
    int_lhs = int_rhs = 0.0
    for _ in range(n):
        m.step(dt / 2, u_d, u_q, T_L)
        f_mid = flows(m)
        m.step(dt / 2, u_d, u_q, T_L)
        f_end = flows(m)
        int_lhs += dt / 6 * (f_prev[0] + 4 * f_mid[0] + f_end[0])
        int_rhs += dt / 6 * (f_prev[1] + 4 * f_mid[1] + f_end[1])
        f_prev = f_end
    dE = stored(m) - E0
    residual = int_lhs - (dE + int_rhs)
    scale = abs(int_lhs) + abs(dE) + abs(int_rhs)
    assert scale > 1.0                                 # a real amount of energy moved
    assert abs(residual) < 1e-7 * scale + 1e-9
    # the speed really varied and the machine really heated/cooled
    assert m.T_s != 90.0 and m.T_r != 60.0


def test_power_terms_use_the_inputs_independently(P, X):
    """p_in and p_cu in PowerTerms are the plain formulas (the balance above is not circular)."""
    m = PMSMMotor(P, X, i_d=-3.0, i_q=7.0, omega_m=40.0, T_s=50.0)
    pt = m.power_terms(10.0, 30.0, 2.0)
    assert pt.p_in == pytest.approx(1.5 * (10.0 * -3.0 + 30.0 * 7.0))
    R = P.R * (1 + 3.93e-3 * 30.0)
    assert pt.p_cu == pytest.approx(1.5 * R * (9.0 + 49.0))
    assert pt.p_load == pytest.approx(80.0)


# ------------------------------------------------------------ cogging

def test_cogging_periodic_zero_mean_spectrum(P, X):
    m = PMSMMotor(P, X)
    N = 4096
    th = np.arange(N) * 2 * math.pi / N
    tc = np.array([m.cogging_torque(t) for t in th])
    period = 2 * math.pi / 24
    for t in th[::97]:
        assert m.cogging_torque(t + period) == pytest.approx(m.cogging_torque(t), abs=1e-12)
    assert abs(tc.mean()) < 1e-12
    spec = np.fft.rfft(tc) * 2 / N
    assert abs(spec[24]) == pytest.approx(0.19, rel=1e-9)
    assert abs(spec[48]) == pytest.approx(0.095, rel=1e-9)
    others = np.delete(np.abs(spec), [24, 48])
    assert others.max() < 1e-12
    assert np.abs(tc).max() <= 0.03 * 9.5
    # t_c = -dW_c/dtheta_m
    for t in th[::301]:
        h = 1e-6
        assert m.cogging_torque(t) == pytest.approx(
            -(m.cogging_energy(t + h) - m.cogging_energy(t - h)) / (2 * h), rel=1e-6, abs=1e-9)


def test_cogging_does_no_net_work_over_a_revolution(P, X):
    """No friction, (almost) no current: the cogging work integrates to -dW_c, W_c is
    2 pi-periodic, so over a revolution it does no net work and the speed returns."""
    Pf = P.replace(B=0.0, T_coulomb=0.0)
    Xf = X.replace(thermal=PMSMThermalParams(k_h=0.0, k_e=0.0), flux=FluxHarmonics(),
                   cogging=CoggingParams(a1=0.25, b1=0.1, a2=-0.05, b2=0.095))
    w0 = 20.0
    m = PMSMMotor(Pf, Xf, omega_m=w0, theta_m=0.3)
    dt = 2e-5
    th0 = m.theta_m
    W0 = m.cogging_energy()
    ws, ths = [m.omega_m], [m.theta_m]
    work = abs_work = 0.0
    while m.theta_m < th0 + 2 * math.pi:
        p0 = m.cogging_torque() * m.omega_m
        e = m.back_emf()                               # terminal voltage = EMF: i stays ~ 0
        m.step(dt, e[0], e[1], 0.0)
        p1 = m.cogging_torque() * m.omega_m
        work += 0.5 * dt * (p0 + p1)
        abs_work += 0.5 * dt * (abs(p0) + abs(p1))
        ws.append(m.omega_m)
        ths.append(m.theta_m)
    ws, ths = np.array(ws), np.array(ths)
    assert ws.max() - ws.min() > 0.005 * w0            # the cogging is felt
    assert abs(m.i_q) < 2e-3
    assert work == pytest.approx(-(m.cogging_energy() - W0), abs=1e-4 * abs_work)
    assert m.cogging_energy(th0 + 2 * math.pi) == pytest.approx(W0, abs=1e-14)
    w_end = np.interp(th0 + 2 * math.pi, ths, ws)
    assert w_end == pytest.approx(w0, rel=1e-4)


# ------------------------------------------------------------ EMF

def test_back_emf_harmonics_at_constant_speed(P, X):
    """No-load terminal voltage (currents held at 0): DC + 6th + 12th in dq, 1/5/7/11/13 in phase."""
    Pj = P.replace(J=1.0e3)                            # constant speed
    wm = 50.0
    we = P.p * wm
    N = 1024
    dt = 2 * math.pi / we / N                          # one electrical revolution
    m = PMSMMotor(Pj, X, omega_m=wm)
    ud, uq, ua, imax = [], [], [], 0.0
    for _ in range(N):
        e = m.back_emf()
        ud.append(e[0])
        uq.append(e[1])
        ua.append(inv_park(m.theta_e, *e)[0])
        m.step(dt, e[0], e[1], 0.0)
        imax = max(imax, abs(m.i_d), abs(m.i_q))
    assert imax < 0.05                                 # held EMF as voltage: i stays ~ 0
    assert m.omega_m == pytest.approx(wm, rel=1e-6)
    Sq = np.fft.rfft(np.array(uq) / we) / N
    Sd = np.fft.rfft(np.array(ud) / we) / N
    assert Sq[0].real == pytest.approx(P.psi_pm, rel=1e-6)
    assert 2 * abs(Sq[6]) == pytest.approx(0.004, rel=2e-3)
    assert 2 * abs(Sq[12]) == pytest.approx(0.002, rel=2e-3)
    assert np.abs(Sd).max() < 1e-6                     # the paper injects the q axis only
    rest = np.delete(np.abs(Sq[:60]), [0, 6, 12])
    assert rest.max() < 1e-5
    Sa = 2 * np.abs(np.fft.rfft(ua)) / N / we
    f = X.flux
    assert Sa[1] == pytest.approx(P.psi_pm, rel=1e-3)
    assert Sa[5] == pytest.approx(5 * abs(f.psi_d6 - f.psi_q6) / 2, rel=5e-3)   # = Psi6/2
    assert Sa[7] == pytest.approx(7 * abs(f.psi_d6 + f.psi_q6) / 2, rel=5e-3)
    assert Sa[11] == pytest.approx(11 * abs(f.psi_d12 - f.psi_q12) / 2, rel=1e-2)
    assert Sa[13] == pytest.approx(13 * abs(f.psi_d12 + f.psi_q12) / 2, rel=1e-2)
    assert Sa[5] == pytest.approx(0.002, rel=5e-3) and Sa[7] == pytest.approx(0.002, rel=5e-3)


# ------------------------------------------------------------ heating

def test_magnet_heating_lowers_flux_cogging_and_torque(P, X):
    m = PMSMMotor(P, X)
    cold = m.emf_coefficients(T_r=20.0)
    hot = m.emf_coefficients(T_r=120.0)                # +100 K at -0.1 %/K
    assert hot.Psi_q0 == pytest.approx(0.9 * cold.Psi_q0)
    assert hot.Psi_q6 == pytest.approx(0.9 * cold.Psi_q6)
    assert m.electromagnetic_torque(0.0, 10.0, 0.1, T_r=120.0) == pytest.approx(
        0.9 * m.electromagnetic_torque(0.0, 10.0, 0.1, T_r=20.0))
    assert m.cogging_torque(0.01, T_r=120.0) == pytest.approx(0.81 * m.cogging_torque(0.01, T_r=20.0))


def test_thermal_network_steady_state(P, X):
    """At the analytic steady state of the two-node network the temperatures do not move."""
    th = X.thermal
    m = PMSMMotor(P, X)
    i_q, wm = 16.5, 200.0
    # fixed point in T_s (R depends on it); losses at speed wm with the iron-loss law
    Ts, Tr = 20.0, 20.0
    for _ in range(200):
        s = 1 + th.alpha_pm * (Tr - th.T_ref)
        Pcu = 1.5 * P.R * (1 + th.alpha_cu * (Ts - th.T_ref)) * i_q ** 2
        Tfe = s * s * (th.k_h * P.p * math.tanh(wm / m.omega_eps) + th.k_e * P.p ** 2 * wm)
        Pfe = Tfe * wm
        G = np.array([[th.G_sa + th.G_sr, -th.G_sr], [-th.G_sr, th.G_sr + th.G_ra]])
        q = np.array([Pcu + (1 - th.f_r) * Pfe + th.G_sa * th.T_amb, th.f_r * Pfe + th.G_ra * th.T_amb])
        Ts, Tr = np.linalg.solve(G, q)
    d = m.derivatives((0.0, i_q, wm, 0.0, Ts, Tr), 0.0, 0.0, 0.0)
    assert abs(d[4]) < 1e-9 and abs(d[5]) < 1e-9
    assert 60.0 < Ts < 160.0 and Tr > 40.0            # a plausible rated heating
    # the hot machine has lost flux
    assert m.remanence_ratio(Tr) < 0.98


def test_series_resistance_and_bad_inputs(P, X):
    m = PMSMMotor(P, X, i_d=2.0)
    d0 = m.derivatives(m.state, 0.0, 0.0)
    m.R_series = 0.1
    d1 = m.derivatives(m.state, 0.0, 0.0)
    assert d1[0] - d0[0] == pytest.approx(-0.1 * 2.0 / P.Ld)
    with pytest.raises(InputError, match="u_1"):
        m.step(1e-4, float("nan"), 0.0)
    with pytest.raises(InputError, match="dt"):
        m.step(0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="frame"):
        m.step(1e-4, 0.0, 0.0, frame="abc")
    with pytest.raises(ParameterError, match="omega_m"):
        m.set_state(0.0, 0.0, float("inf"), 0.0)
    with pytest.raises(ParameterError, match="PMSMParams"):
        PMSMMotor(object())


# ------------------------------------------------------------ magnetic saturation

def test_saturation_flux_map_and_incremental_inductance(P):
    """F_x = L0 i_sat atan(i/i_sat): odd, monotonic, bounded; F' = L0/(1+(i/i_sat)^2) (halved at
    i_sat); the energy's derivative is i F'; the secant L is L0 (1 - i^2/(3 i_sat^2)) for small i."""
    ax, en = SaturationParams.axis_flux, SaturationParams.axis_energy
    L0, s = P.Lq, 6.0
    i = np.linspace(-40.0, 40.0, 401)
    F = np.array([ax(L0, s, x)[0] for x in i])
    assert np.all(np.diff(F) > 0) and np.allclose(F, -F[::-1]) and np.max(np.abs(F)) < L0 * s * math.pi / 2
    assert ax(L0, s, s)[1] == pytest.approx(L0 / 2)
    h = 1e-5
    for x in (-12.0, -1.0, 0.3, 6.0, 25.0):
        assert ax(L0, s, x)[1] == pytest.approx((ax(L0, s, x + h)[0] - ax(L0, s, x - h)[0]) / (2 * h), rel=1e-7)
        assert (en(L0, s, x + h) - en(L0, s, x - h)) / (2 * h) == pytest.approx(x * ax(L0, s, x)[1], rel=1e-6)
    assert ax(L0, s, 0.5)[0] / 0.5 == pytest.approx(L0 * (1 - 0.25 / (3 * s * s)), rel=1e-4)
    assert ax(L0, 0.0, 3.0) == (L0 * 3.0, L0) and en(L0, 0.0, 3.0) == 0.5 * L0 * 9.0


def test_saturated_torque_is_the_coenergy_derivative(P, X):
    """t_e = p dW'/dtheta_e at constant phase currents with W' = 3/2 sum (i_x F_x - W_x) + 3/2 psi_m.i."""
    Pq = P.replace(Lq=0.003)
    m = PMSMMotor(Pq, strong_extras(X).replace(saturation=SATURATED), T_r=70.0)
    ax, en = SaturationParams.axis_flux, SaturationParams.axis_energy
    rng = np.random.default_rng(6)
    for _ in range(20):
        th, ia, ib = rng.uniform(-4, 4), rng.uniform(-20, 20), rng.uniform(-20, 20)

        def coenergy(the):
            i_d, i_q = park(the, ia, ib)
            fd, fq = m.flux_linkage(the)
            wc = sum(i * ax(L, s, i)[0] - en(L, s, i) for L, s, i in ((Pq.Ld, 8.0, i_d), (Pq.Lq, 6.0, i_q)))
            return 1.5 * wc + 1.5 * (fd * i_d + fq * i_q)

        h = 1e-5
        dW = (coenergy(th + h) - coenergy(th - h)) / (2 * h)
        i_d, i_q = park(th, ia, ib)
        assert m.electromagnetic_torque(i_d, i_q, th) == pytest.approx(Pq.p * dW, rel=1e-7, abs=1e-8)


def test_saturated_current_rises_faster_at_high_current(P):
    """At standstill a voltage step's di_q/dt is (u - R i)/L_q,inc(i_q): faster where L has fallen."""
    sat = PMSMExtras(saturation=SaturationParams(i_sat_q=10.0))
    m = PMSMMotor(P, sat)
    for iq in (0.0, 10.0, 20.0):
        d = m.derivatives((0.0, iq, 0.0, 0.0, 20.0, 20.0), 0.0, 50.0)
        assert d[1] == pytest.approx((50.0 - P.R * iq) * (1 + (iq / 10.0) ** 2) / P.Lq, rel=1e-12)
    assert m.current_flux(0.0, 10.0)[3] == pytest.approx(P.Lq / 2)


def test_saturation_default_off_and_its_limit(P, X):
    """Off by default (no section in the mapping, linear path); explicit zeros are the same run
    bit for bit; a huge i_sat converges to the linear model; the section is validated."""
    assert not X.saturation.active and "saturation" not in X.to_mapping()
    assert PMSMExtras.from_mapping(X.to_mapping()) == X

    def run(ex):
        m = PMSMMotor(P.replace(Lq=0.0025), ex, omega_m=30.0, i_q=4.0)
        for k in range(300):
            m.step(1e-4, 5.0 * math.sin(k / 20), 30.0, 1.0)
        return m.state

    base = run(X)
    assert run(X.with_overrides({"saturation": {"i_sat_d": 0.0, "i_sat_q": 0.0}})) == base
    big = run(X.replace(saturation=SaturationParams(i_sat_d=1e5, i_sat_q=1e5)))
    assert big != base
    assert np.allclose(big, base, rtol=1e-7, atol=1e-9)
    with_sat = X.with_overrides('{"saturation": {"i_sat_q": 6}}')
    assert with_sat.to_mapping()["saturation"] == {"i_sat_d": 0.0, "i_sat_q": 6.0}
    assert PMSMExtras.from_mapping(with_sat.to_mapping()) == with_sat
    with pytest.raises(ParameterError, match=r"x\.saturation\.i_sat_q: must be >= 0"):
        X.with_overrides({"saturation": {"i_sat_q": -1.0}}, "x")
    with pytest.raises(ParameterError, match=r"x\.saturation: unknown parameter\(s\) L_sat"):
        X.with_overrides({"saturation": {"L_sat": 1.0}}, "x")
