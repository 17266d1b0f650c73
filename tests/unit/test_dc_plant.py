"""Unit tests of the DC drive plant cores: motor ODE, converter, sensors, load machine, plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from drive_core.errors import InputError, ParameterError
from drive_core.machines import (ConverterParams, LoadParams, SensorParams, load_machine)
from drive_plant.converter import HBridgeConverter
from drive_plant.dc_motor import DCMotor, default_substeps
from drive_plant.dc_plant import DCDrivePlant, PlantMeasurement, PlantTruth
from drive_plant.load_machine import LoadMachine
from drive_plant.sensors import CurrentADC, IncrementalEncoder

DT = 1.0e-4


@pytest.fixture(scope="module")
def festo():
    return load_machine("festo_emms_as_70")


@pytest.fixture(scope="module")
def seed_spec():
    return load_machine("festo_emms_as_70_seed")


def run(plant, n, v, T=0.0, enable=True):
    """Step ``n`` periods with constant inputs; return the truths at t_1 .. t_n."""
    out = []
    for _ in range(n):
        plant.step(v, T, enable)
        out.append(plant.truth())
    return out


# ---------------------------------------------------------------- motor ODE

@pytest.mark.parametrize("name", ["festo_emms_as_70", "festo_emms_as_70_seed"])
def test_derivatives_match_finite_differences_of_integrator(name):
    params = load_machine(name).parameters
    rng = np.random.default_rng(1)
    h = 1e-8

    def fd(state, v, tl, h):
        m = DCMotor(params, *state)
        m.advance(h, v, tl)
        return np.subtract(m.state, state) / h

    for _ in range(20):
        x0 = (rng.uniform(-5, 5), rng.uniform(-400, 400), rng.uniform(-10, 10))
        v, tl = rng.uniform(-400, 400), rng.uniform(-2, 2)
        d = DCMotor(params).derivatives(x0, v, tl)
        # Richardson: forward differences over h and h/2 combined to O(h^2)
        rich = 2.0 * fd(x0, v, tl, h / 2) - fd(x0, v, tl, h)
        for a, b in zip(d, rich):
            assert a == pytest.approx(b, rel=1e-6, abs=1e-4)


def test_derivatives_at_rest_static_friction(festo):
    p = festo.parameters
    m = DCMotor(p)
    # driving torque below breakaway: friction balances it, no acceleration
    i = 0.11 / p.Kt
    assert m.derivatives((i, 0.0, 0.0), 0.0, 0.0)[1] == 0.0
    # above breakaway: accelerates against Coulomb friction only
    i = 0.5 / p.Kt
    dw = m.derivatives((i, 0.0, 0.0), 0.0, 0.0)[1]
    assert dw == pytest.approx((0.5 - p.T_coulomb) / p.J, rel=1e-12)
    # and the integrator agrees over a tiny step
    m.set_state(i, 0.0, 0.0)
    m.advance(1e-9, 0.0, 0.0)
    assert m.omega_m / 1e-9 == pytest.approx(dw, rel=1e-5)


def test_blocked_derivative_consistent_with_converter_law(festo):
    p = festo.parameters
    conv = HBridgeConverter(festo.converter)
    h = 1e-8

    def fd(x0, h):
        m = DCMotor(p, *x0)
        m.advance(h, 123.0, 0.0, blocked_vdc=conv.V_dc)   # v_a ignored when blocked
        return np.subtract(m.state, x0) / h

    for i0, w0 in [(2.0, 300.0), (-1.5, 200.0), (0.7, -100.0), (0.0, 600.0), (0.0, -650.0)]:
        x0 = (i0, w0, 0.0)
        v = conv.blocked_voltage(i0, p.Ke * w0)
        d = DCMotor(p).derivatives(x0, v, 0.0)
        rich = 2.0 * fd(x0, h / 2) - fd(x0, h)
        for a, b in zip(d, rich):
            assert a == pytest.approx(b, rel=1e-6, abs=1e-4)
    # open circuit below the DC link: the current stays exactly zero
    m = DCMotor(p, 0.0, 300.0, 0.0)
    m.advance(1e-3, 0.0, 0.0, substeps=10, blocked_vdc=conv.V_dc)
    assert m.i_a == 0.0


def test_analytic_steady_state_linear_model(seed_spec):
    p = seed_spec.parameters          # no Coulomb friction
    v = 100.0
    m = DCMotor(p)
    for _ in range(2000):            # 0.2 s >> settling time
        m.advance(DT, v, 0.0, substeps=2)
    w_ss = p.Kt * v / (p.R * p.B + p.Ke * p.Kt)
    assert m.omega_m == pytest.approx(w_ss, rel=1e-9)
    assert m.i_a == pytest.approx(p.B * w_ss / p.Kt, rel=1e-8)


def test_step_response_matches_seed_transfer_function(seed_spec):
    """Seed 002 eq. (3): Omega/V = Kt / (J L s^2 + (J R + B L) s + (B R + Ke Kt))."""
    p = seed_spec.parameters
    v = 100.0
    plant = DCDrivePlant(seed_spec, DT)
    truths = run(plant, 300, v)
    t = np.arange(0, 301) * DT
    den = [p.J * p.L, p.J * p.R + p.B * p.L, p.B * p.R + p.Ke * p.Kt]
    w_ref = signal.step(signal.lti([p.Kt], den), T=t)[1][1:]
    i_ref = signal.step(signal.lti([p.J, p.B], den), T=t)[1][1:]
    w = np.array([x.omega_m for x in truths])
    i = np.array([x.i_a for x in truths])
    w_ss = v * p.Kt / den[2]
    assert np.max(np.abs(w - v * w_ref)) < 1e-6 * w_ss
    assert np.max(np.abs(i - v * i_ref)) < 1e-6 * np.max(np.abs(v * i_ref))


def test_load_lag_inside_the_period_matches_lsim(seed_spec):
    """Linear model with voltage and load-machine inputs vs scipy's lsim on a fine grid:
    the load torque must act continuously within each period (not held per period)."""
    p = seed_spec.parameters
    tau = seed_spec.load.tau
    v, T_cmd = 100.0, 2.0
    plant = DCDrivePlant(seed_spec, DT)
    truths = run(plant, 60, v, T_cmd)
    A = [[-p.R / p.L, -p.Ke / p.L], [p.Kt / p.J, -p.B / p.J]]
    Bm = [[1 / p.L, 0.0], [0.0, -1 / p.J]]
    sys = signal.StateSpace(A, Bm, np.eye(2), np.zeros((2, 2)))
    t = np.linspace(0.0, 60 * DT, 60 * 200 + 1)
    u = np.column_stack([np.full_like(t, v), T_cmd * (1 - np.exp(-t / tau))])
    _, y, _ = signal.lsim(sys, u, t)
    y = y[200::200]
    w = np.array([x.omega_m for x in truths])
    i = np.array([x.i_a for x in truths])
    assert np.max(np.abs(w - y[:, 1])) < 1e-6 * np.max(np.abs(w))
    assert np.max(np.abs(i - y[:, 0])) < 1e-6 * np.max(np.abs(i))


def test_energy_balance_with_friction_load_and_reversal(festo):
    """v i = R i^2 + d/dt(L i^2/2 + J w^2/2) + B w^2 + Tc |w| + T_L w (Ke = Kt)."""
    p = festo.parameters
    assert p.Ke == p.Kt
    m = DCMotor(p)
    h = 2e-6
    tau, T_inf = 1e-3, 0.5
    n = 20000
    t = np.arange(n + 1) * h
    v = np.where(t < 0.02, 150.0, -150.0)
    T_L = T_inf * (1.0 - np.exp(-t / tau))
    i = np.empty(n + 1)
    w = np.empty(n + 1)
    i[0], w[0] = m.i_a, m.omega_m
    for k in range(n):
        m.advance(h, float(v[k + 1]), float(T_L[k]), T_L_inf=T_inf, tau_L=tau)
        i[k + 1], w[k + 1] = m.i_a, m.omega_m
    assert w.max() > 100 and w.min() < -100        # it reversed through zero
    trap = lambda y: float(np.sum(0.5 * (y[1:] + y[:-1])) * h)
    e_in = float(np.sum(v[1:] * 0.5 * (i[1:] + i[:-1])) * h)   # v constant within a step
    stored = 0.5 * p.L * i[-1] ** 2 + 0.5 * p.J * w[-1] ** 2
    e_out = (trap(p.R * i ** 2) + trap(p.B * w ** 2) + trap(p.T_coulomb * np.abs(w))
             + trap(T_L * w) + stored)
    assert abs(e_in - e_out) < 1e-5 * trap(np.abs(v * i))


def test_default_substeps_accurate_against_fine_reference(festo):
    """Load step, reversal through zero speed: default substeps vs 64; RK4 4th order."""
    assert default_substeps(festo.parameters, DT, festo.load.tau) == 2
    plants = {n: DCDrivePlant(festo, DT, substeps=n) for n in (1, 2, 64)}
    err = {1: 0.0, 2: 0.0}
    for k in range(400):
        v = 200.0 if k < 200 else -100.0
        T = 0.0 if k < 100 else 1.0
        for pl in plants.values():
            pl.step(v, T)
        ref = plants[64].truth()
        for n in (1, 2):
            x = plants[n].truth()
            err[n] = max(err[n], abs(x.omega_m - ref.omega_m))
            assert x.T_L == ref.T_L
        assert plants[2].truth().i_a == pytest.approx(ref.i_a, abs=1e-6)
    assert plants[64].truth().omega_m < -100.0
    assert err[2] < 5e-5                    # rad/s, while the encoder resolves 1.5 rad/s
    assert err[1] / err[2] > 10.0           # ~2^4: fourth-order convergence


# ----------------------------------------------------------------- friction

def test_stiction_below_breakaway_stays_exactly_at_rest(festo):
    p = festo.parameters
    assert p.T_coulomb < 0.11 < p.T_static
    v = 0.11 / p.Kt * p.R            # steady torque 0.11 N m: above Coulomb, below static
    plant = DCDrivePlant(festo, DT)
    truths = run(plant, 500, v)
    assert truths[-1].T_e == pytest.approx(0.11, rel=1e-6)
    assert all(x.omega_m == 0.0 and x.theta_m == 0.0 for x in truths)
    assert plant.measure().omega_m == 0.0 and plant.measure().theta_m == 0.0
    # load torque below breakaway, no voltage: still at rest
    plant = DCDrivePlant(festo, DT)
    assert all(x.omega_m == 0.0 for x in run(plant, 500, 0.0, 0.11))


def test_breakaway_above_static_at_analytic_time(festo):
    p = festo.parameters
    T_ss = 0.13
    v = T_ss / p.Kt * p.R
    plant = DCDrivePlant(festo, DT)
    truths = run(plant, 200, v)
    # Kt i(t) = T_ss (1 - exp(-t R/L)) reaches T_static at t_b
    t_b = -p.L / p.R * math.log(1.0 - p.T_static / T_ss)
    for x in truths:
        t = x.t_ns * 1e-9
        if t < t_b - 1e-6:
            assert x.omega_m == 0.0
        elif t > t_b + 1e-6:
            assert x.omega_m > 0.0
    assert truths[-1].omega_m > 0.0
    # a load torque above breakaway turns the shaft backwards (it opposes + rotation)
    plant = DCDrivePlant(festo, DT)
    assert run(plant, 100, 0.0, 0.13)[-1].omega_m < 0.0


def test_coast_down_stops_and_stays_at_rest(festo):
    p = festo.parameters
    w0 = 100.0
    plant = DCDrivePlant(festo, DT, omega0=w0)
    truths = run(plant, 1500, 0.0, enable=False)       # gates blocked: i = 0, pure coast
    assert all(x.i_a == 0.0 for x in truths)
    # J dw/dt = -B w - Tc  ->  w(t) = (w0 + Tc/B) exp(-B t/J) - Tc/B, stops at t_stop
    a = p.T_coulomb / p.B
    t_stop = p.J / p.B * math.log((w0 + a) / a)
    for x in truths:
        t = x.t_ns * 1e-9
        if t < t_stop:
            assert x.omega_m == pytest.approx((w0 + a) * math.exp(-p.B * t / p.J) - a, abs=1e-6)
        else:
            assert x.omega_m == 0.0           # exactly, no chattering
    stopped = [x for x in truths if x.t_ns * 1e-9 > t_stop]
    assert len(stopped) > 1000
    assert plant.motor.n_events == 1          # one zero crossing, clamped, then stuck
    assert len({x.theta_m for x in stopped}) == 1


def test_reversal_with_large_torque_does_not_stick(festo):
    plant = DCDrivePlant(festo, DT, omega0=50.0)
    truths = run(plant, 100, -300.0)
    w = [x.omega_m for x in truths]
    assert w[-1] < -50.0
    assert sum(1 for x in w if x == 0.0) == 0


# ------------------------------------------------------------ gate blocking

def test_gate_blocking_current_to_zero_and_stays_speed_coasts(festo):
    p = festo.parameters
    plant = DCDrivePlant(festo, DT)
    run(plant, 1000, 360.0)
    x0 = plant.truth()
    assert x0.i_a > 2.0 and x0.omega_m > 400.0
    assert plant.motor.n_events == 1          # the breakaway at the start
    truths = run(plant, 300, 0.0, enable=False)
    assert all(x.blocked for x in truths)
    # the current reaches zero within the first period (L di/dt ~ -(V_dc + e)) and stays
    assert truths[0].i_a == 0.0
    assert all(x.i_a == 0.0 and x.T_e == 0.0 for x in truths)
    assert plant.motor.n_events == 2          # + one zero crossing of the current, clamped
    # first period: -V_dc while conducting for t_c ~ L i0 / (V_dc + e + R i0/2), then the
    # back-EMF; check the volt-seconds of eq. (1): int v = R Q - L i0 + Ke dtheta
    t_c = p.L * x0.i_a / (festo.converter.V_dc + p.R * x0.i_a / 2 + p.Ke * x0.omega_m)
    assert 40e-6 < t_c < 50e-6
    Q = 0.5 * x0.i_a * t_c                                   # ~linear decay
    v_expect = (p.R * Q - p.L * x0.i_a + p.Ke * (truths[0].theta_m - x0.theta_m)) / DT
    assert truths[0].v_a == pytest.approx(v_expect, abs=0.05)
    fine = DCDrivePlant(festo, DT, substeps=500, omega0=x0.omega_m, i0=x0.i_a)
    fine.step(0.0, 0.0, enable=False)
    assert truths[0].v_a == pytest.approx(fine.truth().v_a, rel=1e-6)
    # open circuit afterwards: the terminal shows the back-EMF (average over the period)
    for a, b in zip(truths[:-1], truths[1:]):
        assert b.v_a == pytest.approx(p.Ke * (b.theta_m - a.theta_m) / DT, rel=1e-12)
    # coasting: J dw/dt = -B w - Tc from the end of the first period
    a = p.T_coulomb / p.B
    w1, t1 = truths[0].omega_m, truths[0].t_ns * 1e-9
    for x in truths[1:]:
        tt = x.t_ns * 1e-9 - t1
        assert x.omega_m == pytest.approx((w1 + a) * math.exp(-p.B * tt / p.J) - a, rel=1e-9)
    # enabling again drives current
    plant.step(360.0, 0.0)
    assert plant.truth().i_a > 1.0 and not plant.truth().blocked


def test_gate_blocking_negative_current(festo):
    plant = DCDrivePlant(festo, DT)
    run(plant, 300, -360.0)
    assert plant.truth().i_a < -1.0
    truths = run(plant, 50, 0.0, enable=False)
    assert all(x.i_a == 0.0 for x in truths)
    assert truths[-1].omega_m < 0.0


def test_gate_blocking_overspeed_brakes_into_dc_link(festo):
    p = festo.parameters
    vdc = festo.converter.V_dc
    w0 = 600.0                      # Ke w0 = 479 V > V_dc: the diodes conduct
    plant = DCDrivePlant(festo, DT, omega0=w0)
    truths = run(plant, 400, 0.0, enable=False)
    assert truths[0].i_a < -0.3                        # braking (generating) current
    assert min(x.i_a for x in truths) < -1.0
    assert truths[0].v_a == pytest.approx(vdc, rel=1e-12)
    assert truths[-1].i_a == 0.0                       # back below the link: open circuit
    k0 = next(k for k, x in enumerate(truths) if x.i_a == 0.0)
    assert all(x.i_a == 0.0 for x in truths[k0:])
    # braked below the link (the L-J circuit is underdamped: the current overshoots)
    assert 0.8 * vdc < p.Ke * truths[k0].omega_m < vdc
    fine = DCDrivePlant(festo, DT, substeps=200, omega0=w0)
    for x in truths[:k0 + 5]:
        fine.step(0.0, 0.0, enable=False)
        assert x.omega_m == pytest.approx(fine.truth().omega_m, rel=1e-8)
        assert x.i_a == pytest.approx(fine.truth().i_a, abs=1e-6)
    assert all(abs(x.v_a) < vdc for x in truths[k0 + 1:])


# --------------------------------------------------------------- converter

def test_converter_clips_at_dc_link(festo):
    vdc = festo.converter.V_dc
    plant = DCDrivePlant(festo, DT)
    plant.step(1000.0, 0.0)
    assert plant.truth().v_a == vdc and plant.measure().v_a == vdc
    plant.step(-1e6, 0.0)
    assert plant.truth().v_a == -vdc
    plant.step(123.0, 0.0)
    assert plant.truth().v_a == 123.0


def test_converter_dead_time_and_device_drop():
    conv = HBridgeConverter(ConverterParams(V_dc=400.0, f_pwm=1e4, dead_time=2e-6, V_device=1.0))
    err = 2 * 2e-6 * 1e4 * 400.0 + 1.0                 # 17 V
    assert conv.applied_voltage(100.0, 1.0) == pytest.approx(100.0 - err)
    assert conv.applied_voltage(100.0, -1.0) == pytest.approx(100.0 + err)
    assert conv.applied_voltage(100.0, 0.0) == 100.0
    assert conv.applied_voltage(1000.0, -1.0) == 400.0
    assert conv.applied_voltage(-1000.0, 1.0) == -400.0
    off = HBridgeConverter(ConverterParams())
    assert off.applied_voltage(100.0, 5.0) == 100.0
    with pytest.raises(ParameterError, match="dead_time"):
        HBridgeConverter(ConverterParams(V_dc=10.0, f_pwm=1e5, dead_time=1e-5))


def test_converter_blocked_law():
    conv = HBridgeConverter(ConverterParams(V_dc=300.0))
    assert conv.blocked_voltage(0.1, 100.0) == -300.0
    assert conv.blocked_voltage(-0.1, 100.0) == 300.0
    assert conv.blocked_voltage(0.0, 100.0) == 100.0
    assert conv.blocked_voltage(0.0, 400.0) == 300.0
    assert conv.blocked_voltage(0.0, -400.0) == -300.0


# ------------------------------------------------------------------ sensors

def test_adc_quantisation_and_clipping():
    sp = SensorParams(adc_bits=12, adc_range=20.0, current_noise=0.0)
    adc = CurrentADC(sp, np.random.default_rng(0))
    q = 40.0 / 4096
    assert adc.resolution == q
    assert adc.sample(0.0) == 0.0
    assert adc.sample(0.49 * q) == 0.0
    assert adc.sample(0.51 * q) == q
    assert adc.sample(-1.51 * q) == -2 * q
    assert adc.sample(2.6) == round(2.6 / q) * q
    assert abs(adc.sample(2.6) - 2.6) <= q / 2
    assert adc.sample(100.0) == 20.0 - q
    assert adc.sample(-100.0) == -20.0
    gained = CurrentADC(sp.replace(current_gain=1.1, current_offset=0.05), np.random.default_rng(0))
    assert gained.sample(2.0) == round((2.2 + 0.05) / q) * q


def test_adc_noise_statistics():
    sp = SensorParams(current_noise=0.05)
    adc = CurrentADC(sp, np.random.default_rng(3))
    x = np.array([adc.sample(1.0) for _ in range(20000)]) - 1.0
    assert abs(x.mean()) < 0.003
    assert x.std() == pytest.approx(math.sqrt(0.05 ** 2 + adc.lsb ** 2 / 12), rel=0.03)


def test_encoder_angle_quantisation():
    enc = IncrementalEncoder(SensorParams(encoder_cpr=4096), DT)
    c = 2 * math.pi / 4096
    assert enc.angle_resolution == c
    assert enc.angle(0.0) == 0.0
    assert enc.angle(10.5 * c) == 10 * c
    assert enc.angle(-1e-9) == -c                      # unwrapped, floor for negative angles
    assert enc.angle(-10.5 * c) == -11 * c
    assert enc.angle(2 * math.pi * 3 + 0.5 * c) == pytest.approx(3 * 4096 * c)
    for th in np.linspace(-20, 20, 101):
        assert 0.0 <= th - enc.angle(th) < c * (1 + 1e-9)


def test_encoder_speed_window_and_resolution():
    sp = SensorParams(encoder_cpr=4096, speed_window=1e-3)
    enc = IncrementalEncoder(sp, DT)
    assert enc.window == 10
    res = 2 * math.pi / (4096 * 1e-3)
    assert enc.speed_resolution == pytest.approx(res)
    assert res == pytest.approx(1.534, abs=1e-3)
    # first sample: no history
    assert enc.sample(0.0)[1] == 0.0
    # before the window fills: difference over what is there
    c = 2 * math.pi / 4096
    assert enc.sample(3.2 * c)[1] == pytest.approx(3 * c / DT)
    assert enc.sample(4.9 * c)[1] == pytest.approx(4 * c / (2 * DT))
    # constant speed: within one count per window, a multiple of the resolution
    enc = IncrementalEncoder(sp, DT)
    w = 123.4
    for k in range(200):
        _, speed = enc.sample(w * k * DT)
        if k >= 10:
            assert abs(speed - w) <= res * (1 + 1e-9)
            assert speed / res == pytest.approx(round(speed / res), abs=1e-6)


def test_plant_measurement_uses_sensor_models(festo):
    plant = DCDrivePlant(festo, DT, seed=5)
    run(plant, 500, 200.0)
    m, x = plant.measure(), plant.truth()
    assert isinstance(m, PlantMeasurement) and isinstance(x, PlantTruth)
    assert m.t_ns == x.t_ns == 500 * 100_000
    assert m.torque_shaft is None
    assert m.theta_m == plant.encoder.angle(x.theta_m)
    assert abs(m.omega_m - x.omega_m) < 2 * plant.encoder.speed_resolution
    assert abs(m.i_a - x.i_a) < 6 * festo.sensors.current_noise + plant.adc.lsb
    assert m.v_a == x.v_a == 200.0
    assert plant.measure() == m                       # sampled once per period


# ------------------------------------------------------------- load machine

def test_load_machine_first_order_lag_and_limit():
    lm = LoadMachine(LoadParams(tau=1e-3, T_max=5.0))
    for k in range(1, 30):
        lm.advance(1.0, DT)
        assert lm.T_L == pytest.approx(1.0 - math.exp(-k * DT / 1e-3), abs=1e-12)
    for _ in range(400):
        lm.advance(10.0, DT)
    assert lm.T_L == pytest.approx(5.0, abs=1e-12) and lm.T_L <= 5.0
    assert lm.torque_at(-10.0, 0.0) == pytest.approx(lm.T_L, abs=1e-14)
    assert lm.torque_at(-10.0, 1.0) == pytest.approx(-5.0)
    with pytest.raises(ParameterError, match="T_L0"):
        LoadMachine(LoadParams(T_max=1.0), T_L0=2.0)


def test_load_torque_opposes_rotation_in_plant(festo):
    p = festo.parameters
    plant = DCDrivePlant(festo, DT)
    run(plant, 1000, 360.0)
    w_noload = plant.truth().omega_m
    truths = run(plant, 1500, 360.0, 1.0)
    x = truths[-1]
    assert x.T_L == pytest.approx(1.0, abs=1e-9)
    assert x.omega_m < w_noload
    # steady state: Kt i = B w + Tc + T_L and V = R i + Ke w
    assert x.i_a == pytest.approx((p.B * x.omega_m + p.T_coulomb + 1.0) / p.Kt, rel=1e-6)
    assert 360.0 == pytest.approx(p.R * x.i_a + p.Ke * x.omega_m, rel=1e-9)
    # the lag as seen by the plant
    plant = DCDrivePlant(festo, DT)
    for k, x in enumerate(run(plant, 10, 0.0, 0.05), start=1):
        assert x.T_L == pytest.approx(0.05 * (1 - math.exp(-k * DT / festo.load.tau)), rel=1e-9)


# ------------------------------------------------------- plant behaviour

def test_determinism_same_seed_and_difference_other_seed(festo):
    def seq(seed):
        plant = DCDrivePlant(festo, DT, seed=seed)
        out = [plant.measure()]
        for k in range(300):
            plant.step(100.0 + 50 * math.sin(k / 20), 0.1)
            out.append(plant.measure())
        return out
    a, b, c = seq(7), seq(7), seq(8)
    assert a == b
    assert [m.i_a for m in a] != [m.i_a for m in c]
    assert [m.theta_m for m in a] == [m.theta_m for m in c]   # noise only in the current


def test_measure_calls_do_not_change_the_noise_sequence(festo):
    p1, p2 = DCDrivePlant(festo, DT, seed=1), DCDrivePlant(festo, DT, seed=1)
    for _ in range(50):
        p1.step(50.0, 0.0)
        p2.step(50.0, 0.0)
        for _ in range(3):
            p2.measure()
        assert p1.measure() == p2.measure()


def test_non_finite_commands_refused_with_message(festo):
    plant = DCDrivePlant(festo, DT)
    assert plant.step(100.0, 0.2) is None
    i_before = plant.truth().i_a
    assert i_before > 0
    msg = plant.step(float("nan"), 0.2)
    assert msg is not None and "v_ref" in msg and "T_load_cmd" not in msg
    x = plant.truth()
    assert x.blocked and x.i_a == 0.0                  # gates blocked, current freewheeled to 0
    assert x.T_L == pytest.approx(plant.load.torque_at(0.2, 0.0), rel=1e-12)
    msg = plant.step(100.0, float("inf"))
    assert msg is not None and "T_load_cmd" in msg and "v_ref" not in msg
    assert plant.truth().blocked and plant.load.T_cmd == 0.2      # previous command kept
    msg = plant.step(float("-inf"), float("nan"))
    assert "v_ref" in msg and "T_load_cmd" in msg
    assert plant.step(100.0, 0.2) is None and not plant.truth().blocked
    with pytest.raises(InputError, match="v_ref"):
        plant.step("fast", 0.0)
    with pytest.raises(InputError, match="T_load_cmd"):
        plant.step(0.0, None)


def test_time_is_integer_ns(festo):
    plant = DCDrivePlant(festo, 1e-4)
    assert plant.t_ns == 0 and plant.measure().t_ns == 0
    assert plant.measure().v_a == 0.0
    for k in range(1, 101):
        plant.step(10.0, 0.0)
        assert plant.t_ns == k * 100_000
    plant = DCDrivePlant(festo, 3.3e-5)
    run(plant, 1000, 0.0)
    assert plant.t_ns == 1000 * 33_000


def test_constructor_validation(festo):
    for bad in (0.0, -1e-4, float("nan"), float("inf"), "0.1", 1e-12):
        with pytest.raises(ParameterError, match="dt"):
            DCDrivePlant(festo, bad)
    with pytest.raises(ParameterError, match="substeps"):
        DCDrivePlant(festo, DT, substeps=0)
    with pytest.raises(ParameterError, match="omega0"):
        DCDrivePlant(festo, DT, omega0=float("nan"))
    with pytest.raises(ParameterError, match="i0"):
        DCDrivePlant(festo, DT, i0=float("inf"))
    with pytest.raises(ParameterError, match="seed"):
        DCDrivePlant(festo, DT, seed=-1)
    with pytest.raises(ParameterError, match="MachineSpec"):
        DCDrivePlant(festo.parameters, DT)
    p = DCDrivePlant(festo, DT, omega0=10.0, i0=1.0)
    assert p.truth().omega_m == 10.0 and p.truth().i_a == 1.0


def test_consistent_machine_no_load_speed_and_current(festo):
    plant = DCDrivePlant(festo, DT)
    x = run(plant, 1500, 360.0)[-1]
    assert x.omega_m == pytest.approx(429.35, rel=0.005)
    assert x.omega_m == pytest.approx(festo.rated.omega, rel=1e-4)
    assert x.i_a == pytest.approx(2.6, rel=0.01)


def test_seed_literal_machine_no_load_speed(seed_spec):
    plant = DCDrivePlant(seed_spec, DT)
    x = run(plant, 1500, 360.0)[-1]
    assert x.omega_m == pytest.approx(666.7, rel=0.002)
    assert x.omega_m > 1.5 * seed_spec.rated.omega      # not the stated 429.4 rad/s


# ------------------------------------------- flywheel coupling (seed 001 Fig. 9-24)

def _flywheel_plant(festo, mode, t_up=0.02, factor=3.0):
    J = festo.parameters.J
    prof = {"kind": "steps", "points": [[0.0, 0.0], [t_up, (factor - 1.0) * J]]}
    return DCDrivePlant(festo, DT, J_extra_profile=prof, J_extra_coupling=mode)


@pytest.mark.parametrize("mode", ["speed", "momentum"])
def test_flywheel_coupling_speed_or_momentum_at_the_instant(festo, mode):
    J = festo.parameters.J
    plant = _flywheel_plant(festo, mode)
    trace = run(plant, 200, 100.0)                 # to t = 20 ms: the flywheel couples now
    before = trace[-1]
    assert trace[-2].J == J and before.J == pytest.approx(3 * J, rel=1e-15)   # J of the next period
    plant.step(100.0, 0.0)
    after = plant.truth()
    # one period later: the integration from the coupled state, compare with a plain plant
    ref = DCDrivePlant(festo, DT)
    ref.motor.set_inertia(before.J)
    w0 = before.omega_m if mode == "speed" else before.omega_m * (J / before.J)
    ref.motor.set_state(before.i_a, w0, before.theta_m)
    ref.step(100.0, 0.0)
    assert after.omega_m == ref.truth().omega_m and after.i_a == ref.truth().i_a
    # momentum: J_0 w_0 = J_1 w_1 at the instant; speed: continuous
    assert abs(after.omega_m - w0) < 0.2 * abs(w0)


def test_flywheel_triples_the_mechanical_time_constant(festo):
    """Accelerating torque / acceleration = J: the same current accelerates 3x slower."""
    p = festo.parameters
    plants = {f: _flywheel_plant(festo, "speed", t_up=1e-3, factor=f) for f in (1.0, 3.0)}
    acc = {}
    for f, pl in plants.items():
        tr = run(pl, 50, 60.0)
        a, b = tr[-2], tr[-1]
        T_net = p.Kt * 0.5 * (a.i_a + b.i_a) - p.B * 0.5 * (a.omega_m + b.omega_m) - p.T_coulomb
        acc[f] = (b.omega_m - a.omega_m) / DT / T_net
    assert acc[1.0] == pytest.approx(1.0 / p.J, rel=2e-3)
    assert acc[3.0] == pytest.approx(1.0 / (3 * p.J), rel=2e-3)


def test_zero_flywheel_profile_gives_the_same_bits(festo):
    a = DCDrivePlant(festo, DT, seed=3)
    b = DCDrivePlant(festo, DT, seed=3, J_extra_profile={"kind": "constant", "value": 0.0})
    assert run(a, 300, 80.0, 0.2) == run(b, 300, 80.0, 0.2)


def test_flywheel_profile_validation(festo):
    with pytest.raises(ParameterError, match="values must be >= 0"):
        DCDrivePlant(festo, DT, J_extra_profile={"kind": "step", "t0": 0.1, "before": 0.0, "after": -1e-5})
    with pytest.raises(ParameterError, match="J_extra_coupling"):
        DCDrivePlant(festo, DT, J_extra_profile={"kind": "constant", "value": 1e-5}, J_extra_coupling="slip")
    with pytest.raises(ParameterError, match="J_extra_profile"):
        DCDrivePlant(festo, DT, J_extra_profile="{not json")
    with pytest.raises(InputError, match="J must be"):
        DCMotor(festo.parameters).set_inertia(0.0)
