"""Unit tests of the composed induction-motor drive plant and its lockstep stage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import ThermalParams
from drive_core.machines import ConverterParams, load_machine
from drive_plant.deep_bar import DeepBarRotor
from drive_plant.im_plant import (IMDrivePlant, IMMeasurement, IMTruth, ThreePhaseInverter,
                                  clarke, inverse_clarke)
from drive_plant.im_plant_stage import IMPlantStage
from drive_plant.induction_motor import steady_state

DT = 1.0e-4
F = 50.0
V_LIN = 540.0 / math.sqrt(3.0)          # linear range of a 540 V inverter (311.8 V)
V_RUN = 300.0                           # peak phase voltage of the V/f tests (inside it)
W_SYNC = 2.0 * math.pi * F / 2          # 157.08 rad/s


@pytest.fixture(scope="module")
def spec():
    return load_machine("aeg_eam90sy4")


class VF:
    """Open-loop V/f generator: frequency ramp 0 -> F in ``ramp`` s, V proportional (boost 5 %)."""

    def __init__(self, V=V_RUN, f=F, ramp=0.5):
        self.V, self.f, self.ramp = V, f, ramp

    def __call__(self, t):
        r = self.ramp
        fr = min(1.0, t / r) if r > 0 else 1.0
        phase = 2 * math.pi * self.f * ((t * t / (2 * r)) if t < r else (r / 2 + t - r))
        vm = self.V * max(fr, 0.05)
        return tuple(vm * math.cos(phase - k * 2 * math.pi / 3) for k in range(3))


def run(plant, n, gen, T=0.0, enable=True, k0=None):
    k0 = plant._k if k0 is None else k0
    for k in range(k0, k0 + n):
        assert plant.step(gen(k * plant.dt), T, enable) is None
    return plant.truth()


@pytest.fixture(scope="module")
def run_up(spec):
    """No-load run-up from standstill (1.5 s), then rated load (2 s); thermal off."""
    plant = IMDrivePlant(spec, DT, seed=3, thermal=False)
    gen = VF()
    idle = run(plant, 15000, gen)
    loaded = run(plant, 20000, gen, T=spec.rated.T)
    return plant, gen, idle, loaded


# ------------------------------------------------------------------ electrical behaviour

def test_no_load_run_up_reaches_near_synchronous_speed(run_up):
    _, _, idle, _ = run_up
    assert isinstance(idle, IMTruth)
    assert 0.99 * W_SYNC < idle.omega_m < W_SYNC
    assert abs(idle.f_slip) < 0.2                       # Hz: friction only
    # near synchronism the deep-bar rotor is at its DC values
    assert idle.Rr == pytest.approx(spec_rr(), rel=2e-3)


def spec_rr():
    return load_machine("aeg_eam90sy4").parameters.Rr


def test_rated_load_steady_state_matches_equivalent_circuit(run_up, spec):
    _, _, _, tr = run_up
    P = spec.parameters
    ss = steady_state(P, V_RUN, 2 * math.pi * F, tr.omega_m, Rs=tr.Rs, Rr=tr.Rr, Llr=tr.Llr)
    assert tr.T_e == pytest.approx(ss.T_e, rel=0.02)
    assert math.hypot(*tr.i_s) == pytest.approx(abs(ss.I_s), rel=0.02)
    # the torque balances the load: rated shaft torque plus friction
    T_f = P.B * tr.omega_m + P.T_coulomb
    assert tr.T_e == pytest.approx(spec.rated.T + T_f, rel=0.01)
    # the plant's slip frequency is the equivalent circuit's
    assert tr.f_slip == pytest.approx(ss.slip * F, rel=0.02)
    assert tr.omega_m < 0.97 * W_SYNC


def test_inverter_clips_to_linear_range_and_drops_zero_sequence():
    inv = ThreePhaseInverter(ConverterParams(V_dc=540.0))
    assert inv.v_max == pytest.approx(V_LIN)
    th = 0.7
    big = tuple(500.0 * math.cos(th - k * 2 * math.pi / 3) + 40.0 for k in range(3))
    va, vb = inv.applied_vector(big)
    assert math.hypot(va, vb) == pytest.approx(V_LIN, rel=1e-12)
    assert math.atan2(vb, va) == pytest.approx(th, abs=1e-12)
    v = inv.applied_voltage(big)
    assert sum(v) == pytest.approx(0.0, abs=1e-9)
    assert v == pytest.approx(tuple(V_LIN * math.cos(th - k * 2 * math.pi / 3) for k in range(3)),
                              rel=1e-12)
    small = tuple(200.0 * math.cos(th - k * 2 * math.pi / 3) for k in range(3))
    assert inv.applied_voltage(small) == pytest.approx(small, abs=1e-9)
    # dead time: the error opposes each phase current
    inv_dt = ThreePhaseInverter(ConverterParams(V_dc=540.0, dead_time=2e-6, f_pwm=10000.0))
    assert inv_dt.dv_error == pytest.approx(10.8)
    va, vb = inv_dt.applied_vector((0.0, 0.0, 0.0), (1.0, -0.5, -0.5))
    assert (va, vb) == pytest.approx(clarke(-10.8, 10.8, 10.8))


def test_inverter_overmodulation_realises_the_hexagon():
    V = 556.0
    inv = ThreePhaseInverter(ConverterParams(V_dc=V), overmodulation=True)
    for th, r in ((0.0, 2 * V / 3), (math.pi / 6, V / math.sqrt(3)), (0.4, None)):
        va, vb = inv.applied_vector(tuple(900.0 * math.cos(th - k * 2 * math.pi / 3) for k in range(3)))
        a, b, c = inverse_clarke(va, vb)
        assert max(a, b, c) - min(a, b, c) == pytest.approx(V, rel=1e-12)   # on the boundary
        assert math.atan2(vb, va) == pytest.approx(th, abs=1e-12)          # at constant angle
        if r is not None:
            assert math.hypot(va, vb) == pytest.approx(r, rel=1e-12)
    # inside the hexagon but outside the circle: applied as is
    ref = tuple(330.0 * math.cos(0.1 - k * 2 * math.pi / 3) for k in range(3))
    assert inv.applied_voltage(ref) == pytest.approx(ref, abs=1e-9)
    # the rated phase peak 326.6 V rotating: the hexagon cuts only short arcs, the
    # fundamental keeps 99.6 % (the circle alone: 321/326.6 = 98.3 %)
    th = np.linspace(0, 2 * math.pi, 3600, endpoint=False)
    v = np.array([inv.applied_vector(tuple(326.6 * math.cos(t - k * 2 * math.pi / 3) for k in range(3)))
                  for t in th])
    fund = np.mean(v[:, 0] * np.cos(th) + v[:, 1] * np.sin(th))
    assert 0.995 * 326.6 < fund < 326.6


def test_plant_applies_clipped_voltage(spec):
    plant = IMDrivePlant(spec, DT, thermal=False, overmodulation=False)
    v_lin = spec.converter.V_dc / math.sqrt(3.0)
    ref = tuple(600.0 * math.cos(-k * 2 * math.pi / 3) for k in range(3))
    plant.step(ref, 0.0)
    v = plant.measure().v_abc
    assert math.hypot(*clarke(*v)) == pytest.approx(v_lin, rel=1e-12)
    assert v[0] == pytest.approx(v_lin)
    # the rig's default inverter overmodulates: on a phase axis up to 2/3 V_dc
    plant = IMDrivePlant(spec, DT, thermal=False)
    plant.step(ref, 0.0)
    assert plant.measure().v_abc[0] == pytest.approx(2.0 / 3.0 * spec.converter.V_dc)


def test_measured_currents_sum_to_zero_with_adc_resolution(run_up, spec):
    plant = run_up[0]
    lsb = 2 * spec.sensors.adc_range / 2 ** spec.sensors.adc_bits
    assert plant.adcs[0].resolution == pytest.approx(lsb)
    sums = []
    for k in range(200):
        plant.step(run_up[1]((plant._k) * DT), spec.rated.T)
        m = plant.measure()
        tr = plant.truth()
        for meas, true in zip(m.i_abc, tr.i_abc):
            assert meas / lsb == pytest.approx(round(meas / lsb), abs=1e-9)
            assert abs(meas - true) < 6 * spec.sensors.current_noise
        sums.append(sum(m.i_abc))
    sums = np.asarray(sums)
    assert abs(sums.mean()) < 3e-3
    # three independent noises: std of the sum ~ sqrt(3) sigma
    assert sums.std() == pytest.approx(math.sqrt(3) * spec.sensors.current_noise, rel=0.3)


def test_encoder_resolution(run_up):
    plant = run_up[0]
    q = 2 * math.pi / 1024
    assert plant.encoder.angle_resolution == pytest.approx(q)
    m, tr = plant.measure(), plant.truth()
    assert m.theta_m / q == pytest.approx(round(m.theta_m / q), abs=1e-6)
    assert 0.0 <= tr.theta_m - m.theta_m < q
    assert m.omega_m == pytest.approx(tr.omega_m, abs=plant.encoder.speed_resolution + 1.0)


# ------------------------------------------------------------------------- gate blocking

def test_gate_blocking_zero_torque_and_coasting(spec):
    P = spec.parameters
    plant = IMDrivePlant(spec, DT, seed=1, thermal=False)
    gen = VF()
    before = run(plant, 12000, gen)
    assert math.hypot(*before.i_s) > 1.0
    w0 = before.omega_m
    plant.step(gen(plant._k * DT), 0.0, enable=False)
    tr = plant.truth()
    assert tr.blocked and abs(tr.T_e) < 1e-12          # zero up to rounding
    assert max(abs(i) for i in tr.i_s) < 1e-12
    # the rotor flux is continuous through the quench and then decays with Lr / Rr
    psi0 = math.hypot(*before.psi_r)
    assert math.hypot(*tr.psi_r) == pytest.approx(psi0 * math.exp(-DT * before.Rr / P.Lr), rel=1e-3)
    ws = []
    for _ in range(999):
        plant.step(gen(plant._k * DT), 0.0, enable=False)
        t = plant.truth()
        assert abs(t.T_e) < 1e-12 and t.blocked
        ws.append(t.omega_m)
    # coasting: friction only, d omega / dt = -(B omega + T_c) / J
    decel = (w0 - ws[-1]) / 0.1
    expected = (P.B * 0.5 * (w0 + ws[-1]) + P.T_coulomb) / P.J
    assert decel == pytest.approx(expected, rel=0.02)
    assert all(abs(i) < 0.05 for i in plant.measure().i_abc)
    # the rotor flux has decayed by exp(-0.1 s Rr/Lr) and the stator sees its EMF
    assert math.hypot(*plant.truth().psi_r) == pytest.approx(
        psi0 * math.exp(-0.1 * before.Rr / P.Lr), rel=0.01)
    emf = math.hypot(*clarke(*plant.measure().v_abc))
    assert emf == pytest.approx(P.Lm / P.Lr * P.p * ws[-1] * math.hypot(*plant.truth().psi_r), rel=0.02)
    # gates re-enabled: torque again
    run(plant, 2000, gen)
    assert plant.truth().T_e > 0.05 and not plant.truth().blocked


# ----------------------------------------------------------------- thermal and deep bar

def test_thermal_resistances_rise_at_thermal_period(spec):
    P = spec.parameters
    fast = ThermalParams(C_s=3600.0 / 500, C_r=900.0 / 500)   # accelerated heating
    plant = IMDrivePlant(spec, DT, thermal=True, thermal_period=0.05, thermal_params=fast)
    assert plant.thermal_steps == 500
    gen = VF()
    temps = []
    for k in range(25000):
        plant.step(gen(k * DT), spec.rated.T if k >= 10000 else 0.0)
        temps.append(plant.truth().T_stator)
    temps = np.asarray(temps)
    # the temperatures change only at the thermal steps
    changes = np.nonzero(np.diff(temps))[0] + 1            # indices where a new value appears
    assert np.all((changes + 1) % 500 == 0)
    tr = plant.truth()
    assert tr.T_stator > 40.0 and tr.T_rotor > 40.0
    alpha_cu, alpha_al = fast.alpha_s, fast.alpha_r
    assert tr.Rs == pytest.approx(P.Rs * (1 + alpha_cu * (tr.T_stator - 20.0)), rel=1e-12)
    assert tr.Rs > 1.08 * P.Rs
    # near synchronism the deep bar adds ~nothing: Rr follows the aluminium law
    assert tr.Rr == pytest.approx(P.Rr * (1 + alpha_al * (tr.T_rotor - 20.0)), rel=5e-3)
    assert tr.Rr > 1.08 * P.Rr
    m = plant.measure()
    assert (m.T_stator, m.T_rotor) == (tr.T_stator, tr.T_rotor)
    # without the thermal network: temperatures and resistances stay cold
    cold = IMDrivePlant(spec, DT, thermal=False)
    run(cold, 2000, gen, T=spec.rated.T)
    assert cold.truth().T_stator == 20.0 and cold.truth().Rs == P.Rs


def test_deep_bar_rr_higher_at_standstill_than_near_synchronism(spec, run_up):
    P = spec.parameters
    plant = IMDrivePlant(spec, DT, thermal=False)
    # a low 50 Hz voltage: starting torque below breakaway, the rotor stays at rest
    gen = VF(V=20.0, ramp=0.0)
    tr = run(plant, 8000, gen)                 # past the start-up DC flux transient
    assert tr.omega_m == 0.0
    assert tr.f_slip == pytest.approx(F, rel=1e-3)
    Rr50, Llr50 = DeepBarRotor(P.Rr, P.Llr)(F, 20.0)
    assert tr.Rr == pytest.approx(Rr50, rel=1e-3)
    assert tr.Llr == pytest.approx(Llr50, rel=1e-3)
    idle = run_up[2]
    assert tr.Rr > 1.15 * idle.Rr
    assert tr.Llr < idle.Llr
    # deep bar off: DC values at standstill too
    flat = IMDrivePlant(spec, DT, thermal=False, deep_bar=False)
    t2 = run(flat, 500, gen)
    assert t2.Rr == P.Rr and t2.Llr == P.Llr


# ------------------------------------------------------------ determinism, refusals, API

def test_determinism_by_seed(spec):
    def trace(seed):
        plant = IMDrivePlant(spec, DT, seed=seed)
        gen = VF()
        out = []
        for k in range(800):
            plant.step(gen(k * DT), 1.0)
            out.append(plant.measure())
        return out

    a, b, c = trace(7), trace(7), trace(8)
    assert a == b
    assert a != c
    assert [m.theta_m for m in a] == [m.theta_m for m in c]   # noise only in the currents


def test_nan_command_refused(spec):
    plant = IMDrivePlant(spec, DT, thermal=False)
    gen = VF()
    run(plant, 3000, gen, T=2.0)
    msg = plant.step((float("nan"), 0.0, 0.0), 2.0)
    assert msg and "refused" in msg and "v_abc_ref" in msg
    tr = plant.truth()
    assert tr.blocked and abs(tr.T_e) < 1e-12
    msg = plant.step(gen(plant._k * DT), float("inf"))
    assert msg and "T_load_cmd" in msg
    assert plant.load.T_cmd == 2.0                # previous command kept
    assert plant.step(gen(plant._k * DT), 2.0) is None
    assert not plant.truth().blocked
    with pytest.raises(InputError):
        plant.step((1.0, 2.0), 0.0)
    with pytest.raises(InputError):
        plant.step(("a", 0.0, 0.0), 0.0)
    with pytest.raises(InputError):
        plant.step(1.0, 0.0)


def test_api_and_validation(spec):
    with pytest.raises(ParameterError):
        IMDrivePlant(load_machine("festo_emms_as_70"), DT)
    with pytest.raises(ParameterError):
        IMDrivePlant(spec, 0.0)
    with pytest.raises(ParameterError):
        IMDrivePlant(spec, DT, seed=-1)
    plant = IMDrivePlant(spec, DT, omega0=50.0)
    m = plant.measure()
    assert isinstance(m, IMMeasurement) and m.t_ns == 0 and m.v_abc == (0.0, 0.0, 0.0)
    assert plant.truth().omega_m == 50.0
    plant.step((0.0, 0.0, 0.0), 0.0)
    assert plant.t_ns == 100_000 and plant.measure() == plant.measure()
    assert inverse_clarke(*clarke(1.0, -0.25, -0.75)) == pytest.approx((1.0, -0.25, -0.75))


# --------------------------------------------------------------------------------- stage

def test_stage_flat_outputs_and_stamps(spec):
    stage = IMPlantStage({"dt": DT, "use_protection": False, "thermal_period": 0.01})
    assert stage.master and stage.leading and stage.name == "plant"
    assert [i.key for i in stage.inputs_used()] == ["voltage_command", "load_torque_command"]
    gen = VF()
    stamped = {0: stage.initial_outputs()}
    for k in range(6000):
        va, vb, vc = gen(k * DT)
        out = stage.step(k, k * stage.dt_ns, {"voltage_command": {"x": va, "y": vb, "z": vc},
                                              "load_torque_command": {"torque_z": 0.5}})
        stamped[(k + 1) * stage.dt_ns] = out      # leading: stamped t_k + dt
    assert sorted(stamped) == [k * 100_000 for k in range(6001)]
    for out in (stamped[0], stamped[600_000_000]):
        assert set(out) == set(IMPlantStage.OUTPUTS)
        assert set(out["phase_currents"]) == {"x", "y", "z"}
        assert set(out["phase_voltages"]) == {"x", "y", "z"}
        assert set(out["shaft"]) == {"position", "velocity", "effort"}
        for key in ("temperature_stator", "temperature_rotor"):
            assert set(out[key]) == {"temperature", "variance"} and out[key]["variance"] == 0.0
    last = stamped[600_000_000]
    m = stage.plant.measure()
    assert m.t_ns == 600_000_000
    assert (last["phase_currents"]["x"], last["phase_currents"]["y"],
            last["phase_currents"]["z"]) == m.i_abc
    assert last["shaft"]["velocity"] > 0.5 * W_SYNC
    assert last["temperature_stator"]["temperature"] > 20.0
    assert sum(last["phase_voltages"].values()) == pytest.approx(0.0, abs=1e-9)
    assert stage.refusals == []
    # a NaN command is refused and logged; protection's safe state blocks without a command
    stage.step(6000, 6000 * stage.dt_ns, {"voltage_command": {"x": float("nan"), "y": 0.0, "z": 0.0},
                                          "load_torque_command": {"torque_z": 0.5}})
    assert len(stage.refusals) == 1 and stage.plant.truth().blocked


def test_stage_protection_and_composed_run(spec):
    from drive_core.stage import Stage
    from drive_rig.composed import ComposedRun

    stage = IMPlantStage({"dt": DT, "machine_overrides": '{"parameters": {"J": 0.004}}'})
    assert stage.spec.parameters.J == 0.004
    assert stage.missing(1, {"protection_limits": {"x": 3.0, "y": 0.0, "z": 0.0},
                             "load_torque_command": {"torque_z": 0.0}}) == []
    stage.step(0, 0, {"voltage_command": None, "protection_limits": {"x": 3.0, "y": 0.0, "z": 0.0},
                      "load_torque_command": {"torque_z": 0.0}})
    assert stage.plant.truth().blocked

    class VFStage(Stage):
        name = "vf"
        OUTPUTS = ("voltage_command", "load_torque_command")

        def step(self, k, t_ns, inputs):
            va, vb, vc = VF()(t_ns * 1e-9)
            return {"voltage_command": {"x": va, "y": vb, "z": vc},
                    "load_torque_command": {"torque_z": 0.0}}

    plant = IMPlantStage({"dt": DT, "use_protection": False})
    seen = []
    ComposedRun([plant, VFStage({"dt": DT})]).run(0.05, sink=lambda key, t, v: seen.append((key, t)))
    stamps = sorted({t for key, t in seen if key == "temperature_rotor"})
    assert stamps == [k * 100_000 for k in range(501)]
