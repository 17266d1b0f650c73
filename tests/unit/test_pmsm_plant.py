"""Unit tests of the composed PMSM drive plant (seed 003) and its lockstep stage."""

from __future__ import annotations

import math

import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_core.pmsm_params import grcar_pmac_extras
from drive_plant.im_plant import clarke
from drive_plant.pmsm_plant import PMSMDrivePlant, PMSMMeasurement, PMSMTruth
from drive_plant.pmsm_plant_stage import PMSMPlantStage

DT = 1.0e-4
V_LIN = 300.0 / math.sqrt(3.0)       # linear range of the rig's inverter (173.2 V)


@pytest.fixture(scope="module")
def spec():
    return load_machine("grcar_pmac")


def _drag(plant) -> float:
    """Load torque [N m] that holds the speed against friction and iron-loss drag (i = 0)."""
    m = plant.motor
    return m.derivatives(m.state, 0.0, 0.0, 0.0)[2] * m.params.J


def test_open_circuit_back_emf_at_constant_speed(spec):
    """Gates blocked, the load machine holds 100 rad/s: v_abc is the EMF p omega psi_pm, i = 0."""
    w0 = 100.0
    plant = PMSMDrivePlant(spec, DT, omega0=w0)
    T_hold = _drag(plant)               # negative: the load machine drives the shaft
    assert T_hold < 0.0
    for _ in range(300):
        plant.step((0.0, 0.0, 0.0), T_hold, enable=False)
    tr, me = plant.truth(), plant.measure()
    assert tr.blocked and tr.i_dq == (0.0, 0.0) and tr.T_e == 0.0
    assert max(abs(i) for i in me.i_abc) < 0.05                # ADC noise, 1 LSB
    assert abs(tr.omega_m - w0) < 0.1                        # only the 1 ms load-machine lag
    va, vb = clarke(*me.v_abc)
    emf = spec.parameters.p * tr.omega_m * spec.parameters.psi_pm
    assert math.hypot(va, vb) == pytest.approx(emf, rel=2e-3)
    # q-axis EMF: the voltage vector leads the magnet (d) axis by 90 degrees (mid-period angle)
    th = tr.theta_e - 0.5 * spec.parameters.p * tr.omega_m * DT
    assert math.atan2(vb, va) == pytest.approx(math.remainder(th + math.pi / 2, 2 * math.pi), abs=2e-3)
    assert abs(me.omega_m - w0) < 2.0                        # encoder: 1.5 rad/s per count


def test_open_circuit_emf_with_harmonics_and_magnet_heating(spec):
    """With the Grčar harmonics the EMF magnitude ripples by ~Psi_q6/Psi0; hotter magnets, less EMF."""
    plant = PMSMDrivePlant(spec, DT, omega0=100.0, extras=grcar_pmac_extras())
    T_hold = _drag(plant)
    mags = []
    for _ in range(400):
        plant.step((0.0, 0.0, 0.0), T_hold, enable=False)
        mags.append(math.hypot(*clarke(*plant.measure().v_abc)))
    ripple = (max(mags[100:]) - min(mags[100:])) / (2 * 400 * 0.0957)
    assert 0.02 < ripple < 0.08          # (0.004 + 0.002) / 0.0957 = 6 % peak, averaged over a period
    hot = PMSMDrivePlant(spec, DT, omega0=100.0)
    hot.motor.T_r = 120.0                # -10 % remanence
    hot.step((0.0, 0.0, 0.0), 0.0, enable=False)
    assert hot.truth().flux_ratio == pytest.approx(0.9)
    assert math.hypot(*clarke(*hot.measure().v_abc)) == pytest.approx(0.9 * 400 * 0.0957, rel=3e-3)
    assert hot.measure().T_magnet == pytest.approx(120.0, abs=0.1)


def test_inverter_clipping(spec):
    plant = PMSMDrivePlant(spec, DT)
    big = 500.0
    ref = (big, -0.5 * big, -0.5 * big)
    assert plant.step(ref, 0.0) is None
    va, vb = clarke(*plant.measure().v_abc)
    assert math.hypot(va, vb) == pytest.approx(V_LIN, rel=1e-12)
    assert math.atan2(vb, va) == pytest.approx(0.0, abs=1e-12)
    assert sum(plant.measure().v_abc) == pytest.approx(0.0, abs=1e-9)
    # inside the linear range the reference is applied as is (zero sequence removed)
    plant.step((50.0 + 7.0, -25.0 + 7.0, -25.0 + 7.0), 0.0)
    assert plant.measure().v_abc == pytest.approx((50.0, -25.0, -25.0), abs=1e-12)


def test_gate_blocking_zero_current_and_torque(spec):
    plant = PMSMDrivePlant(spec, DT)
    for _ in range(50):                                   # build up current at standstill
        plant.step((20.0, -10.0, -10.0), 0.0)
    assert abs(plant.truth().i_dq[0]) > 10.0
    plant.step((20.0, -10.0, -10.0), 0.0, enable=False)
    tr = plant.truth()
    assert tr.blocked and tr.i_dq == (0.0, 0.0) and tr.T_e == 0.0
    assert max(abs(i) for i in plant.measure().i_abc) < 0.05     # ADC noise, 1 LSB
    plant.step((20.0, -10.0, -10.0), 0.0, enable=True)
    assert not plant.truth().blocked and abs(plant.truth().i_dq[0]) > 0.5


def test_non_finite_command_refused(spec):
    plant = PMSMDrivePlant(spec, DT)
    plant.step((0.0, 0.0, 0.0), 1.0)
    T_cmd = plant.load.T_cmd
    msg = plant.step((math.nan, 0.0, 0.0), 1.0)
    assert msg and "v_abc_ref" in msg and plant.truth().blocked
    msg = plant.step((1.0, 0.0, -1.0), math.inf)
    assert msg and "T_load_cmd" in msg and plant.load.T_cmd == T_cmd
    assert plant.step((1.0, 0.0, -1.0), 1.0) is None and not plant.truth().blocked
    with pytest.raises(InputError):
        plant.step((1.0, 2.0), 0.0)
    with pytest.raises(InputError):
        plant.step((1.0, 2.0, "x"), 0.0)
    with pytest.raises(ParameterError):
        PMSMDrivePlant(load_machine("aeg_eam90sy4"), DT)
    with pytest.raises(ParameterError):
        PMSMDrivePlant(spec, 0.0)


def test_determinism_and_seed(spec):
    def run(seed):
        plant = PMSMDrivePlant(spec, DT, seed=seed, extras=grcar_pmac_extras())
        out = []
        for k in range(300):
            th = 2 * math.pi * 20.0 * k * DT
            plant.step((15 * math.cos(th), 15 * math.cos(th - 2.0944), 15 * math.cos(th + 2.0944)), 0.3)
            out.append(plant.measure())
        return out, plant.truth()

    a, ta = run(3)
    b, tb = run(3)
    c, _ = run(4)
    assert a == b and ta == tb
    assert [m.i_abc for m in a] != [m.i_abc for m in c]
    assert isinstance(a[0], PMSMMeasurement) and isinstance(ta, PMSMTruth)


def test_stage_outputs_and_stamps():
    from drive_core.stage import Stage
    from drive_rig.composed import ComposedRun

    stage = PMSMPlantStage({"dt": DT, "harmonics": False, "cogging": False})
    assert stage.extras.cogging.peak() == 0.0 and stage.extras.flux.psi_q6 == 0.0
    out = stage.initial_outputs()
    assert set(out) == set(PMSMPlantStage.OUTPUTS)
    assert out["shaft"]["effort"] is None and out["temperature_rotor"]["temperature"] == 20.0
    # safe state: no voltage command needed while the enable is 0
    assert stage.missing(1, {"protection_limits": {"x": 3.0, "y": 0.0, "z": 0.0},
                             "load_torque_command": {"torque_z": 0.0}}) == []
    stage.step(0, 0, {"voltage_command": None, "protection_limits": {"x": 3.0, "y": 0.0, "z": 0.0},
                      "load_torque_command": {"torque_z": 0.0}})
    assert stage.plant.truth().blocked
    stage.step(1, DT, {"voltage_command": {"x": math.nan, "y": 0.0, "z": 0.0},
                       "protection_limits": None, "load_torque_command": {"torque_z": 0.0}})
    assert len(stage.refusals) == 1
    assert "magnet" in stage.describe()["temperature_rotor"]

    class Cmd(Stage):
        name = "cmd"
        OUTPUTS = ("voltage_command", "load_torque_command")

        def step(self, k, t_ns, inputs):
            return {"voltage_command": {"x": 10.0, "y": -5.0, "z": -5.0},
                    "load_torque_command": {"torque_z": 0.0}}

    plant = PMSMPlantStage({"dt": DT, "use_protection": False})
    seen = []
    ComposedRun([plant, Cmd({"dt": DT})]).run(0.01, sink=lambda key, t, v: seen.append((key, t, v)))
    for key in PMSMPlantStage.OUTPUTS:
        stamps = sorted(t for k, t, _ in seen if k == key)
        assert stamps == [k * 100_000 for k in range(101)], key
    last = [v for k, t, v in seen if k == "phase_currents" and t == 10_000_000][0]
    assert last["x"] > 1.0 and last["x"] + last["y"] + last["z"] == pytest.approx(0.0, abs=0.1)


def test_stage_extras_parameter_sizes_the_truth_plant():
    """``extras`` overlays PMSMExtras sections on the switched extras, validated, names the key."""
    stage = PMSMPlantStage({"dt": DT, "harmonics": False, "cogging": False,
                            "extras": '{"cogging": {"a1": 0.1}, "flux_emf": {"Psi_q6": 0.002}, '
                                      '"thermal": {"C_s": 50.0}, "saturation": {"i_sat_q": 20.0}}',
                            "thermal_speedup": 2.0})
    ex = stage.extras
    assert ex.cogging.a1 == 0.1 and ex.cogging.b2 == 0.0           # cogging switch off, a1 added
    assert ex.flux.emf_coefficients(0.1).Psi_q6 == pytest.approx(0.002)
    assert ex.thermal.C_s == 25.0 and ex.thermal.G_sa == grcar_pmac_extras().thermal.G_sa
    assert ex.saturation.i_sat_q == 20.0 and stage.plant.motor.extras is ex
    assert stage.describe()["extras"]["saturation"]["i_sat_q"] == 20.0
    # YAML text works as well; empty text leaves the switched extras alone
    assert PMSMPlantStage({"dt": DT, "extras": "saturation: {i_sat_d: 5}"}).extras.saturation.i_sat_d == 5.0
    assert PMSMPlantStage({"dt": DT, "extras": ""}).extras == grcar_pmac_extras()
    for text, msg in (('{"saturation": {"i_sat_q": -2}}', r"plant\.extras\.saturation\.i_sat_q: must be >= 0"),
                      ('{"cogging": {"a9": 1}}', r"plant\.extras\.cogging: unknown parameter\(s\) a9"),
                      ('{"magnets": {}}', r"plant\.extras: unknown section 'magnets'"),
                      ('{"thermal": 3}', r"plant\.extras\.thermal: must be a mapping"),
                      ('{"flux": {}, "flux_emf": {}}', r"plant\.extras: give flux or flux_emf"),
                      ("[1, 2]", r"plant\.extras: must be a mapping of sections"),
                      ("{a: [", r"plant\.extras: not valid JSON/YAML")):
        with pytest.raises(ParameterError, match=msg):
            PMSMPlantStage({"dt": DT, "extras": text})
