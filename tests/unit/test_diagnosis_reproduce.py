"""Re-running the recorded experiment with the updated model (drive_diagnosis.reproduce, issue 5
item 6): a DC recording with a hidden Coulomb friction, diagnosed, re-run with the nominal and
the updated model; the truth reproduces it exactly; a recording without a scenario is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from drive_core.errors import RigError
from drive_core.machines import load_machine
from drive_diagnosis.bench import generate
from drive_diagnosis.reproduce import (MIN_SHARE, ratios, recorded_scenario, reproduce,
                                       updated_plant_config)

T_C, T_S = 0.16, 0.19          # the truth's Coulomb and breakaway torque [N m] (machine file: 0.1, 0.12)


def _case():
    return {"index": 0, "kind": "dc", "machine": "festo_emms_as_70", "hidden": ["coulomb_friction"],
            "sizes": {}, "nominal_overrides": {"parameters": {"R": 6.71 * 1.02, "J": 6.9e-5 * 0.98}},
            "truth_overrides": {"parameters": {"T_coulomb": T_C, "T_static": T_S}}, "extras": {},
            "voltages": True, "seed": 5}


@pytest.fixture(scope="module")
def coulomb(tmp_path_factory):
    """1 s of the benchmark excitation (two speed reversals) from a DC truth plant with a
    Coulomb friction 0.06 N m above the nominal model's, diagnosed with ``rerun``."""
    from drive_diagnosis.diagnose import diagnose
    tmp = tmp_path_factory.mktemp("reproduce")
    bag = generate(_case(), tmp, duration=1.0)
    d = diagnose(bag, json_out=tmp / "d.json", report_dir=tmp / "rep", rerun=True)
    return tmp, bag, d


def test_updated_rerun_reproduces_the_recording_nominal_does_not(coulomb):
    tmp, bag, d = coulomb
    assert [e["name"] for e in d.effects] == ["coulomb_friction"]
    rep = d.reproduction
    i, th = rep.signals["i_a"], rep.signals["theta_m"]
    # closed loop: the missing friction is a current offset at the same speed in the nominal re-run
    assert i["nominal_rms"] > 5 * i["updated_rms"], i
    assert th["nominal_rms"] > 5 * th["updated_rms"], th
    assert set(rep.signals) == {"omega_m", "theta_m", "i_a", "v_a"}
    # the updated re-run's remaining difference is the loop's sensitivity floor, not more
    assert i["updated_rms"] < 3 * i["floor_rms"], i
    # into the JSON and the report, with the figure
    js = json.loads((tmp / "d.json").read_text())
    assert js["reproduction"]["signals"]["i_a"]["ratio"] == pytest.approx(i["ratio"])
    r = ratios(js)
    assert r["torque_current"] == pytest.approx(i["ratio"]) and r["theta_m"] == pytest.approx(th["ratio"])
    md = (tmp / "rep" / "report.md").read_text()
    assert "## Reproducing the recording" in md and "rerun/reproduction.png" in md
    assert (tmp / "rep" / "rerun" / "reproduction.png").stat().st_size < 300_000


def test_the_truth_reproduces_the_recording_exactly(coulomb, tmp_path):
    """Same seed, same nodes: the plant with the truth gives the recording sample for sample
    (what makes the comparison's zero mean something)."""
    _, bag, d = coulomb
    m = load_machine("festo_emms_as_70").to_mapping()
    m["parameters"].update(T_coulomb=T_C, T_static=T_S)
    (tmp_path / "truth.model.yaml").write_text(yaml.safe_dump(m))
    rep = reproduce(bag, model=tmp_path / "truth.model.yaml", out_dir=tmp_path, figure=False, floor=False)
    for s, v in rep.signals.items():
        assert v["updated_rms"] == 0.0, (s, v)
        assert v["nominal_rms"] > 0.0, (s, v)


def test_recording_without_a_scenario_is_refused_the_diagnosis_stands(coulomb, tmp_path):
    from drive_core.topics import TOPICS
    from drive_diagnosis.diagnose import diagnose
    from drive_rig.bagio import BagWriter, read_bag, read_description

    _, bag, _ = coulomb
    desc = read_description(bag)
    foreign = tmp_path / "foreign"
    rec = read_bag(bag)
    keep = ("phase_currents", "phase_voltages", "shaft", "load_torque_command")
    with BagWriter(foreign, description={"machine": desc["machine"]}) as w:   # a machine, no experiment
        for key in keep:
            td = rec.topic(key)
            cols = [f for f in td.fields]
            for k, t in enumerate(td.t_ns[:6000]):
                w.write(key, int(t), {f: float(td[f][k]) for f in cols})
    assert all(k in TOPICS for k in keep)
    with pytest.raises(RigError, match="the experiment cannot be re-run: .*names no rig scenario"):
        reproduce(foreign, model=tmp_path / "x.yaml")
    d = diagnose(foreign, json_out=tmp_path / "f.json", rerun=True)
    assert "cannot be re-run" in d.reproduction["refused"]
    js = json.loads((tmp_path / "f.json").read_text())
    assert "cannot be re-run" in js["reproduction"]["refused"] and "effects" in js
    assert ratios(js) == {"refused": js["reproduction"]["refused"]}


def test_recorded_scenario_refusals():
    with pytest.raises(RigError, match="names no rig scenario"):
        recorded_scenario({"machine": {}})
    with pytest.raises(RigError, match="does not know"):
        recorded_scenario({"scenario": "no_such_experiment", "nodes": {}})
    with pytest.raises(RigError, match="not an executable of the rig"):
        recorded_scenario({"scenario": "speed_step", "duration": 1.0,
                           "nodes": {"plant": {"package": "x", "executable": "y", "parameters": {}}}})


def test_plant_config_of_the_updated_model():
    """The updated machine file's sections become ``machine_overrides``; PMSM extras the plant
    stage's ``extras``; the IM switches its ``deep_bar``/``thermal`` parameters, a fitted share
    outside the plant's (0, 1] clipped to [MIN_SHARE, 1] with a note."""
    from drive_plant.im_plant_stage import deep_bar_params
    m = {"machine": "dc", "name": "x", "parameters": {"R": 1.0}, "sensors": {"current_gain": 1.01},
         "description": "not a section"}
    cfg = updated_plant_config({"machine": "festo_emms_as_70", "seed": 3}, "dc", m, None)
    assert json.loads(cfg["machine_overrides"]) == {"parameters": {"R": 1.0}, "sensors": {"current_gain": 1.01}}
    assert cfg["seed"] == 3 and "extras" not in cfg
    ex = {"cogging": {"a1": 0.1}, "flux_emf": {"Psi_q6": np.float64(0.002)}}
    assert json.loads(updated_plant_config({}, "pmsm", m, ex)["extras"]) == {"cogging": {"a1": 0.1},
                                                                             "flux_emf": {"Psi_q6": 0.002}}
    notes: list = []
    im = {"thermal": False, "deep_bar": True, "ambient": 25.0, "thermal_period": 0.1, "thermal_params": {},
          "deep_bar_shares": {"share_R": 0.6, "share_L": 0.0}}
    c = updated_plant_config({"thermal": True, "deep_bar": False}, "induction", m, im, notes)
    assert c["deep_bar"] is True and c["thermal"] is False and c["ambient"] == 25.0 and c["thermal_params"] == ""
    p = deep_bar_params(c["deep_bar_params"])
    assert p.share_R == 0.6 and p.share_L == MIN_SHARE
    assert len(notes) == 1 and "share_L" in notes[0]
    c = updated_plant_config({}, "induction", m, dict(im, deep_bar=False))
    assert c["deep_bar"] is False and c["deep_bar_params"] == ""
    c = updated_plant_config({}, "induction", m, dict(im, deep_bar_shares={"share_R": 1.018, "share_L": 0.5}))
    assert deep_bar_params(c["deep_bar_params"]).share_R == 1.0
    c = updated_plant_config({}, "induction", m, dict(im, deep_bar_shares={"share_R": 0.0, "share_L": 0.0}))
    assert c["deep_bar"] is False and c["deep_bar_params"] == ""
