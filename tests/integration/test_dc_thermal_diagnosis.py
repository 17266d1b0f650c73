"""A DC recording whose truth plant heats its winding (the plant's thermal network, configured
through its public parameters), diagnosed by ``rig diagnose`` in its own process: named
``thermal_resistance`` with the rise within 15 %, the updated machine file carries a winding
network that, driven by the recorded current, ends at the plant's rise."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drive_core.machines import load_machine
from drive_diagnosis.bench import generate
from drive_diagnosis.signals import load_recording, nominal_model, prepare
from drive_plant.plant_kernels import motor_parameters, winding_response
from tests.rigcli import run_rig

pytestmark = pytest.mark.integration


def test_dc_winding_heating_named_and_modelled(tmp_path):
    case = {"index": 0, "kind": "dc", "machine": "festo_emms_as_70", "hidden": ["thermal_resistance"],
            "sizes": {"thermal_resistance": {"temperature_rise_K_target": 50.0}},
            "nominal_overrides": {"parameters": {"R": 6.71 * 0.98, "J": 6.9e-5 * 1.02, "B": 0.0045985 * 0.98}},
            "truth_overrides": {}, "extras": {"thermal_target_K": 50.0}, "voltages": True, "seed": 11}
    bag = generate(case, tmp_path)
    rise = case["sizes"]["thermal_resistance"]["temperature_rise_K"]
    assert 35.0 < rise < 70.0
    assert "C_w" not in json.dumps(load_recording(bag).description)   # the truth stays out of the bag
    out = tmp_path / "d.json"
    rc, log = run_rig(["diagnose", str(bag), "--json", str(out)], tmp_path / "log.txt")
    assert rc == 0, log
    d = json.loads(out.read_text())
    assert [e["name"] for e in d["effects"]] == ["thermal_resistance"], log
    p = d["effects"][0]["parameters"]
    assert p["temperature_rise_K"] == pytest.approx(rise, rel=0.15)
    spec = load_machine(tmp_path / "d.model.yaml")
    assert spec.parameters.thermal
    rec = load_recording(bag)
    sig = prepare(rec, nominal_model(rec))
    sim = winding_response(np.ascontiguousarray(sig.i_a, dtype=float), sig.dt, motor_parameters(spec.parameters))
    assert sim[-1] == pytest.approx(p["temperature_rise_K"], rel=0.05)
