"""Unit tests of drive_core.machines: built-in files, validation, dump/load round trip."""

from __future__ import annotations

import copy
import math

import pytest
import yaml

from drive_core.errors import ParameterError
from drive_core.machines import (MACHINE_DIR, ConverterParams, DCMachineParams, LoadParams,
                                 MachineSpec, SensorParams, builtin_machines, dump_machine,
                                 load_machine, machine_from_mapping)

BUILTIN = ["festo_emms_as_70", "festo_emms_as_70_seed"]


def base_mapping(name="festo_emms_as_70"):
    return yaml.safe_load((MACHINE_DIR / f"{name}.yaml").read_text())


def test_builtin_list():
    assert set(BUILTIN) <= set(builtin_machines())


@pytest.mark.parametrize("name", BUILTIN)
def test_load_builtin(name):
    spec = load_machine(name)
    assert isinstance(spec, MachineSpec)
    assert spec.machine == "dc" and spec.name == name
    assert isinstance(spec.parameters, DCMachineParams)
    assert isinstance(spec.converter, ConverterParams)
    assert isinstance(spec.sensors, SensorParams) and isinstance(spec.sensors.encoder_cpr, int)
    assert isinstance(spec.load, LoadParams)
    p = spec.parameters
    assert p.R == 6.71 and p.L == 0.01344 and p.J == 6.9e-5      # the seed's values
    assert spec.converter.V_dc == 400.0 and spec.load.T_max == 5.0
    # same by path
    assert load_machine(MACHINE_DIR / f"{name}.yaml") == spec


def test_consistent_set_derivation():
    """festo_emms_as_70.yaml: k = (V - R I0)/omega0, k I0 = B omega0 + Tc, I_r = T_r/k."""
    spec = load_machine("festo_emms_as_70")
    p, r = spec.parameters, spec.rated
    w0 = 4100 * 2 * math.pi / 60
    k = (360.0 - 6.71 * 2.6) / w0
    assert p.Kt == p.Ke == pytest.approx(k, rel=1e-6)
    assert p.B == pytest.approx((k * 2.6 - p.T_coulomb) / w0, rel=1e-4)
    assert r.I == pytest.approx(r.T / k, rel=1e-3)
    assert r.omega == pytest.approx(w0, rel=1e-5)
    assert p.T_breakaway == p.T_static == 0.12


def test_seed_set_is_literal_and_inconsistent():
    p = load_machine("festo_emms_as_70_seed").parameters
    assert (p.Kt, p.Ke, p.B) == (0.864, 0.4986, 0.00533)
    assert p.Kt / p.Ke == pytest.approx(math.sqrt(3), rel=1e-3)
    assert 360 * p.Kt / (p.B * p.R + p.Ke * p.Kt) == pytest.approx(666.7, abs=0.2)
    assert p.T_coulomb == p.T_static == p.T_breakaway == 0.0


def test_unknown_key_named():
    data = base_mapping()
    data["parameters"]["Rs"] = 1.0
    with pytest.raises(ParameterError, match=r"parameters.*unknown.*\bRs\b"):
        machine_from_mapping(data)
    data = base_mapping()
    data["sensors"]["encoder_ppr"] = 1024
    with pytest.raises(ParameterError, match="encoder_ppr"):
        machine_from_mapping(data)
    data = base_mapping()
    data["thermal"] = {}
    with pytest.raises(ParameterError, match="thermal"):
        machine_from_mapping(data)


@pytest.mark.parametrize("key", ["R", "L", "Ke", "Kt", "J", "B"])
def test_missing_key_named(key):
    data = base_mapping()
    del data["parameters"][key]
    with pytest.raises(ParameterError, match=rf"parameters\.{key}: missing"):
        machine_from_mapping(data)


def test_optional_keys_default():
    data = base_mapping()
    del data["parameters"]["T_coulomb"], data["parameters"]["T_static"]
    del data["converter"], data["load"]
    spec = machine_from_mapping(data)
    assert spec.parameters.T_coulomb == 0.0 and spec.converter == ConverterParams()
    assert spec.load == LoadParams()


@pytest.mark.parametrize("section,key,value,rule", [
    ("parameters", "R", -6.71, "> 0"),
    ("parameters", "J", 0.0, "> 0"),
    ("parameters", "L", 0, "> 0"),
    ("parameters", "B", -1e-3, ">= 0"),
    ("parameters", "T_coulomb", -0.1, ">= 0"),
    ("converter", "V_dc", -400.0, "> 0"),
    ("load", "tau", 0.0, "> 0"),
    ("sensors", "encoder_cpr", 0, "a positive integer"),
    ("sensors", "encoder_cpr", 100.5, "a positive integer"),
])
def test_non_physical_value_named(section, key, value, rule):
    data = base_mapping()
    data[section][key] = value
    with pytest.raises(ParameterError, match=rf"{section}\.{key}: must be {rule}"):
        machine_from_mapping(data)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "6.71", None, True])
def test_non_finite_or_non_numeric_named(value):
    data = base_mapping()
    data["parameters"]["R"] = value
    with pytest.raises(ParameterError, match=r"parameters\.R: must be"):
        machine_from_mapping(data)


def test_nan_in_yaml_file(tmp_path):
    text = (MACHINE_DIR / "festo_emms_as_70.yaml").read_text().replace("J: 6.9e-5", "J: .nan")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=r"parameters\.J: must be finite"):
        load_machine(path)


def test_static_below_coulomb_named():
    data = base_mapping()
    data["parameters"]["T_static"] = 0.05          # < T_coulomb = 0.1
    with pytest.raises(ParameterError, match=r"parameters\.T_static.*T_coulomb"):
        machine_from_mapping(data)
    data["parameters"]["T_static"] = 0.0           # 0 means "equal to T_coulomb"
    assert machine_from_mapping(data).parameters.T_breakaway == 0.1


def test_machine_kind_and_file_errors(tmp_path):
    data = base_mapping()
    data["machine"] = "stepper"
    with pytest.raises(ParameterError, match="machine must be one of"):
        machine_from_mapping(data)
    with pytest.raises(ParameterError, match="unknown machine 'no_such_motor'"):
        load_machine("no_such_motor")
    with pytest.raises(ParameterError, match="does not exist"):
        load_machine(tmp_path / "missing.yaml")
    bad = tmp_path / "broken.yaml"
    bad.write_text("machine: dc\nparameters: [1, 2\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_machine(bad)
    with pytest.raises(ParameterError, match="mapping"):
        machine_from_mapping([1, 2])


@pytest.mark.parametrize("name", BUILTIN)
def test_dump_load_round_trip(name, tmp_path):
    spec = load_machine(name)
    path = tmp_path / f"{name}_copy.yaml"
    path.write_text(dump_machine(spec))
    again = load_machine(path)
    assert again == spec
    assert again.to_mapping() == spec.to_mapping()


def test_replace_parameters_validates():
    spec = load_machine("festo_emms_as_70")
    detuned = spec.replace_parameters(J=1.25 * spec.parameters.J)
    assert detuned.parameters.J == pytest.approx(8.625e-5)
    assert detuned.parameters.R == spec.parameters.R and spec.parameters.J == 6.9e-5
    with pytest.raises(ParameterError, match="R"):
        spec.replace_parameters(R=-1.0)


def test_mapping_not_mutated():
    data = base_mapping()
    before = copy.deepcopy(data)
    machine_from_mapping(data)
    assert data == before


def test_exponent_floats_without_a_dot_are_numbers(tmp_path):
    """YAML 1.1 reads ``1e-4`` as a string; machine files, overrides and sidecars written by
    hand or by json.dumps (``2e-06``) must still give numbers."""
    import json

    from drive_core.machines import load_machine, load_machine_with_overrides

    spec = load_machine_with_overrides("festo_emms_as_70",
                                       json.dumps({"parameters": {"J": 2e-6}, "converter": {"dead_time": 1e-6}}))
    assert spec.parameters.J == 2e-6 and spec.converter.dead_time == 1e-6
    f = tmp_path / "m.yaml"
    f.write_text("machine: dc\nparameters:\n  R: 5.0\n  L: 6e-3\n  Ke: 0.1\n  Kt: 0.1\n  J: 1E-4\n  B: 1e-5\n")
    p = load_machine(f).parameters
    assert (p.L, p.J, p.B) == (6e-3, 1e-4, 1e-5)


# -- recorded machines (contract, "CSV recordings") ---------------------------------------

def test_nameplate_keys_are_kept_and_reported_not_refused():
    data = base_mapping()
    data["rated"].update(P=150.0, f=50.0, cos_phi=0.82, eta=0.9, n_rpm=3000, maker="ACME")
    spec = machine_from_mapping(data)
    assert (spec.rated.P, spec.rated.f, spec.rated.cos_phi, spec.rated.eta) == (150.0, 50.0, 0.82, 0.9)
    assert spec.rated.other == {"maker": "ACME", "n_rpm": 3000}
    # written back as given (the updated model keeps the user's nameplate)
    assert machine_from_mapping(spec.to_mapping()).rated.other == spec.rated.other
    for key, value in (("cos_phi", 1.2), ("eta", 1.5), ("P", -3.0)):
        bad = base_mapping()
        bad["rated"][key] = value
        with pytest.raises(ParameterError, match=rf"rated\.{key}"):
            machine_from_mapping(bad)
    bad = base_mapping()
    bad["rated"]["plate"] = {"nested": 1}
    with pytest.raises(ParameterError, match=r"rated\.plate"):
        machine_from_mapping(bad)


def test_a_current_controlled_drives_sidecar_needs_only_the_mechanical_parameters():
    """dc: Kt, J, B; the electrical R, L, Ke are unknown (partial=True), not an error; a
    machine to simulate (partial=False) still needs them; the mechanical ones stay required."""
    data = {"machine": "dc", "parameters": {"Kt": 0.8, "J": 7e-5, "B": 4e-3}}
    spec = machine_from_mapping(data, partial=True)
    assert spec.unknown == ("R", "L", "Ke") and not spec.electrical_known
    assert spec.parameters.R is None and spec.parameters.Kt == 0.8
    assert "R" not in spec.to_mapping()["parameters"]
    with pytest.raises(ParameterError, match=r"parameters\.R: missing"):
        machine_from_mapping(data)
    with pytest.raises(ParameterError, match=r"parameters\.J: missing"):
        machine_from_mapping({"machine": "dc", "parameters": {"Kt": 0.8, "B": 0.0}}, partial=True)
    pm = machine_from_mapping({"machine": "pmsm", "parameters": {"psi_pm": 0.01, "p": 7, "J": 1e-5, "B": 0.0}},
                              partial=True)
    assert pm.unknown == ("R", "Ld", "Lq")
    full = machine_from_mapping(base_mapping(), partial=True)
    assert full.unknown == () and full.electrical_known


def test_a_sidecars_timing_block():
    from drive_core.machines import RecordingTiming
    t = RecordingTiming.from_mapping({"control_period": 1e-4, "voltage_ref_delay": 1.5}, "timing")
    assert (t.control_period, t.voltage_ref_delay, t.speed_filter_tau) == (1e-4, 1.5, None)
    for bad, match in (({"voltage_ref_delay": -1}, "voltage_ref_delay"), ({"voltage_ref_delay": 9}, "0..4"),
                       ({"control_period": 0}, "control_period"), ({"delay": 1}, "unknown")):
        with pytest.raises(ParameterError, match=match):
            RecordingTiming.from_mapping(bad, "timing")
