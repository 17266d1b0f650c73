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
                      tmp_path / "log.txt")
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
                       "--json", str(out)], tmp_path / "log.txt")
    assert rc == 0, log
    d = json.loads(out.read_text())
    emf = [e for e in d["effects"] if e["name"] == "back_emf_error"]
    assert emf, d["effects"]
    p = emf[0]["parameters"]
    assert p["Ke"] == pytest.approx(0.7978, rel=0.03) and p["Kt"] == pytest.approx(0.7978, rel=0.03)
    assert "0.5771" in emf[0]["evidence"]          # the nominal Ke/Kt the recording contradicts


def test_saturated_pmsm_from_the_plant_named_saturation(tmp_path):
    """A truth PMSM plant with q-axis saturation (extras.saturation, the atan flux map: L_q,inc
    down 46 % at rated current), a nominal model 2 % off, 1 s of the benchmark's closed-loop
    excitation: ``rig diagnose`` names saturation (only), recovers i_sat and writes it into the
    updated extras, which the plant loads."""
    from drive_core.machines import load_machine
    from drive_core.pmsm_params import PMSMExtras
    from drive_core.yamlio import safe_load

    P = load_machine("grcar_pmac").parameters
    i_sat = 18.0
    case = {"index": 2, "kind": "pmsm", "machine": "grcar_pmac", "hidden": ["saturation"],
            "sizes": {"saturation": {"i_sat_q_A": i_sat}},
            "nominal_overrides": {"parameters": {"R": P.R * 1.02, "Lq": P.Lq * 0.98, "Ld": P.Ld * 0.98,
                                                 "J": P.J * 1.02}},
            "truth_overrides": {}, "extras": {"saturation": {"i_sat_q": i_sat}}, "voltages": True, "seed": 11}
    bag = generate(case, tmp_path, duration=1.0)
    from drive_diagnosis.signals import load_recording
    desc = load_recording(bag).description                     # the nominal model only
    assert "i_sat" not in json.dumps(desc) and desc["machine"]["parameters"]["Lq"] == pytest.approx(P.Lq * 0.98)
    out = tmp_path / "sat.json"
    rc, log = run_rig(["diagnose", str(bag), "--json", str(out)], tmp_path / "log.txt")
    assert rc == 0, log
    d = json.loads(out.read_text())
    assert [e["name"] for e in d["effects"]] == ["saturation"], log
    p = d["effects"][0]["parameters"]
    assert p["i_sat_q_A"] == pytest.approx(i_sat, rel=0.15)
    ex = PMSMExtras.from_mapping(safe_load((tmp_path / "sat.model.extras.yaml").read_text()), "updated")
    assert ex.saturation.i_sat_q == pytest.approx(p["i_sat_q_A"])
    # the equation it lives in (Ed/Eq one-step-ahead, held out) improves a lot; the 2 ms
    # multiple-shooting current windows only a little (a small di/dt effect under sensor noise)
    assert d["effects"][0]["improvement"] > 3.0
    for sig in ("id", "iq"):
        assert d["fit"]["after"][sig]["rms"] < d["fit"]["before"][sig]["rms"]
