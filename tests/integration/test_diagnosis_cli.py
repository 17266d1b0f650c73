"""``rig diagnose`` end to end: a composed-run recording with a hidden effect, diagnosed by
the command in its own process (nothing of the truth reaches it but the bag)."""

from __future__ import annotations

import json

import pytest

from drive_core.machines import MACHINE_DIR
from drive_diagnosis.bench import generate
from tests.rigcli import run_rig

pytestmark = pytest.mark.integration


def _case(hidden, truth, sizes, idx=0):
    return {"index": idx, "kind": "dc", "machine": "festo_emms_as_70", "hidden": hidden, "sizes": sizes,
            # the nominal model a few % off, as a commissioning engineer's would be
            "nominal_overrides": {"parameters": {"R": 6.71 * 1.02, "J": 6.9e-5 * 0.98, "B": 0.0045985 * 1.02}},
            "truth_overrides": truth, "extras": {}, "voltages": True, "seed": 7}


def test_hidden_coulomb_friction_named_by_the_cli(tmp_path):
    case = _case(["coulomb_friction"], {"parameters": {"T_coulomb": 0.16, "T_static": 0.19}},
                 {"coulomb_friction": {"dT_c": 0.06}})
    bag = generate(case, tmp_path)
    out = tmp_path / "d.json"
    rc, log = run_rig(["diagnose", str(bag), "--json", str(out), "--report", str(tmp_path / "rep")],
                      tmp_path / "log.txt", timeout=60)
    assert rc == 0, log
    d = json.loads(out.read_text())
    names = [e["name"] for e in d["effects"]]
    assert names == ["coulomb_friction"], log
    p = d["effects"][0]["parameters"]
    assert p["T_coulomb"] - 0.1 == pytest.approx(0.06, rel=0.15)
    assert d["fit"]["held_out"] is True
    assert d["fit"]["before"]["theta_m"]["rms"] > 3 * d["fit"]["after"]["theta_m"]["rms"]
    model = (tmp_path / "d.model.yaml").read_text()
    assert "T_coulomb: 0.1" in model and (tmp_path / "rep" / "report.md").exists()
    from drive_core.machines import load_machine
    assert load_machine(tmp_path / "d.model.yaml").parameters.T_coulomb == pytest.approx(0.16, rel=0.05)


def test_seed002_datasheet_model_points_to_back_emf_inconsistency(tmp_path):
    """Seed 002: the datasheet's Ke/Kt (sqrt 3 apart) against a recording consistent with its
    no-load speed and current (the rig's consistent machine is built from those two values)."""
    bag = generate(_case([], {}, {}, idx=1) | {"nominal_overrides": {}}, tmp_path)
    out = tmp_path / "s.json"
    rc, log = run_rig(["diagnose", str(bag), "--model", str(MACHINE_DIR / "festo_emms_as_70_seed.yaml"),
                       "--json", str(out)], tmp_path / "log.txt", timeout=60)
    assert rc == 0, log
    d = json.loads(out.read_text())
    emf = [e for e in d["effects"] if e["name"] == "back_emf_error"]
    assert emf, d["effects"]
    p = emf[0]["parameters"]
    assert p["Ke"] == pytest.approx(0.7978, rel=0.03) and p["Kt"] == pytest.approx(0.7978, rel=0.03)
    assert "0.5771" in emf[0]["evidence"]          # the nominal Ke/Kt the recording contradicts
