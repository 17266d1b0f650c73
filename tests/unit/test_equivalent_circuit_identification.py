"""Autonomous equivalent-circuit identification (seed 001 §9.2.2, Fig. 9-8) on the rig's IM core."""

import cmath
import math

import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_estimators.equivalent_circuit_identification import (
    EquivalentCircuitIdentification, IdentificationConfig, N_PER_PERIOD_SEED, circuit_from_tests,
    fourier_fundamental, t_circuit_impedance)
from drive_plant.induction_motor import InductionMotor
from drive_rig.im_identification_figures import rated_phase_amplitude, rig_spec, run_identification

SPEC = rig_spec()                      # the rig's motor, inverter dead time 2 us + 1 V
P = SPEC.parameters
W = 2 * math.pi * 50.0
#: a short sequence (4 periods per test, shorter waits) for the unit tests
FAST = IdentificationConfig(V_noload=rated_phase_amplitude(SPEC), I_locked=2.5 * math.sqrt(2),
                            repeats=4, t_ramp=0.3, t_settle_noload=0.3, t_settle_locked=0.5,
                            dc_tolerance=3e-3, t_dc_check=0.05, t_dc_record=0.02)


def test_fourier_fundamental_of_sampled_and_held_signals():
    N = N_PER_PERIOD_SEED
    k = np.arange(3 * N)
    X = 2.3 * cmath.exp(0.7j)
    x = (X * np.exp(2j * math.pi * k / N)).real + 0.4 + 0.1 * np.cos(3 * 2 * math.pi * k / N)
    assert np.allclose(fourier_fundamental(x, N), X, atol=1e-12)
    # a complex space vector: its positive-sequence part only
    z = X * np.exp(2j * math.pi * k / N) + 0.5 * np.exp(-2j * math.pi * k / N)
    assert np.allclose(fourier_fundamental(z, N), X, atol=1e-12)
    # a staircase held over each interval (values at the interval centres): the fundamental
    # of the continuous staircase, by fine integration, is the held-sample result
    xs = (X * np.exp(2j * math.pi * (k + 0.5) / N)).real
    fine = np.repeat(xs[:N], 200)
    tf = (np.arange(N * 200) + 0.5) / (N * 200)
    X_cont = 2 * np.mean(fine * np.exp(-2j * math.pi * tf))
    assert fourier_fundamental(xs, N, offset=0.5, held=True)[0] == pytest.approx(X_cont, abs=1e-8)
    assert abs(fourier_fundamental(xs, N, offset=0.5)[0] - X_cont) > 1e-4
    with pytest.raises(InputError, match="whole number of periods"):
        fourier_fundamental(x[:-1], N)


def test_circuit_from_tests_inverts_the_t_circuit_exactly():
    slip = 6e-4
    Z_nl = t_circuit_impedance(P.Rs, P.Rr, P.Lls, P.Llr, P.Lm, W, slip)
    Z_lr = t_circuit_impedance(P.Rs, P.Rr, P.Lls, P.Llr, P.Lm, W, 1.0)
    c = circuit_from_tests(P.Rs, Z_nl, W, slip, Z_lr, W, leakage_ratio=P.Lls / P.Llr)
    assert max(abs(e) for e in c.errors(P).values()) < 1e-9
    # the textbook approximation (magnetising branch ignored at standstill) is 11 % low on Rr
    cl = circuit_from_tests(P.Rs, Z_nl, W, slip, Z_lr, W, classical=True)
    assert -0.13 < cl.errors(P)["Rr"] < -0.09
    # a different split is honoured
    c2 = circuit_from_tests(P.Rs, Z_nl, W, slip, Z_lr, W, leakage_ratio=0.4 / 0.6)
    assert c2.Lls / c2.Llr == pytest.approx(0.4 / 0.6)
    with pytest.raises(InputError, match="inductive"):
        circuit_from_tests(P.Rs, complex(10, -1), W, slip, Z_lr, W)


def test_single_phase_supply_gives_no_torque_at_standstill():
    """The reason the locked-rotor test needs no lock: a pulsating (one phase pair) field."""
    motor = InductionMotor(P.replace(T_static=0.0, T_coulomb=0.0))
    dt = 1e-4
    for k in range(500):
        vb = 80.0 * math.cos(W * (k + 0.5) * dt)
        motor.advance(dt, 0.0, vb, 0.0)
        assert motor.electromagnetic_torque() == 0.0
    assert motor.omega_m == 0.0 and abs(motor.currents()[1]) > 1.0
    # the same amplitude as a rotating field starts the rotor
    rot = InductionMotor(P.replace(T_static=0.0, T_coulomb=0.0))
    for k in range(500):
        v = 80.0 * cmath.exp(1j * W * (k + 0.5) * dt)
        rot.advance(dt, v.real, v.imag, 0.0)
    assert rot.omega_m > 1.0


def test_identification_on_the_rig_motor_with_sensor_noise():
    """DC, single-phase locked-rotor and no-load tests with the ADC noise and quantisation and
    the inverter dead time on, the rig's applied-voltage measurement: every parameter within
    0.5 % of the machine file."""
    r = run_identification(SPEC, FAST, voltage="applied", noise=True, seed=3)
    err = r.circuit.errors(P)
    assert max(abs(e) for e in err.values()) < 5e-3, err
    assert r.omega_m_lr_max == 0.0                        # the rotor never moved
    assert 0.0 < r.slip_nl < 2e-3                         # friction slip only
    assert r.Z_lr_periods.size == FAST.repeats
    # the classical approximation from the same measurements errs by ~11 % on Rr
    assert r.classical.errors(P)["Rr"] < -0.09


def test_reference_voltage_with_dead_time_biases_the_rotor_resistance():
    """Without voltage sensing the dead-time error, in phase with the current, reads as rotor
    resistance; the dead-time feed-forward restores the result."""
    bad = run_identification(SPEC, FAST, voltage="reference", seed=3)
    assert bad.circuit.errors(P)["Rr"] > 0.3
    # the DC slope is immune: one DC point alone would read the dead-time offset as resistance
    assert abs(bad.circuit.errors(P)["Rs"]) < 5e-3
    (u1, i1), _ = bad.dc_points
    assert u1 / (2 * i1) > 1.5 * P.Rs


def test_dead_time_feed_forward_restores_the_identification():
    good = run_identification(SPEC, FAST, voltage="reference", compensate=True, seed=3)
    err = good.circuit.errors(P)
    assert max(abs(e) for e in err.values()) < 0.01, err


def test_bad_configuration_and_input_are_refused():
    with pytest.raises(ParameterError, match="repeats"):
        IdentificationConfig(repeats=0)
    with pytest.raises(ParameterError, match="V_dc_test"):
        IdentificationConfig(V_dc_test=(20.0, 10.0))
    with pytest.raises(ParameterError, match="p must be"):
        EquivalentCircuitIdentification(0)
    ident = EquivalentCircuitIdentification(P.p, FAST)
    assert ident.dt == pytest.approx(1 / (50 * 167))
    with pytest.raises(InputError, match="finite"):
        ident.step((0.0, float("nan"), 0.0), (0.0, 0.0, 0.0), 0.0)
    with pytest.raises(InputError, match="not finished"):
        ident.result()
