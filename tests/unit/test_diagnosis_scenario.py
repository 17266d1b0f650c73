"""The concealed-effect benchmark's experiment is one named, parameterised scenario,
``diagnosis_excitation`` (drive_rig.scenarios), and the benchmark's nominal scenario is it."""

import json

import pytest

from drive_core.errors import RigError
from drive_core.profiles import Profile
from drive_diagnosis import bench
from drive_rig import scenarios

KINDS = ("dc", "pmsm", "induction")


def test_registered_with_its_parameters():
    assert "diagnosis_excitation" in scenarios.names()
    params = scenarios.parameters("diagnosis_excitation")
    assert params == {"kind": "dc", "duration": 2.0, "seed": 0, "machine_overrides": ""}
    assert "reversals and load steps" in scenarios.doc("diagnosis_excitation")
    # the command line's form: -p kind=pmsm -p duration=1 -p seed=3 (strings coerced)
    sc = scenarios.make("diagnosis_excitation", kind="pmsm", duration="1", seed="3")
    assert sc.name == "diagnosis_excitation" and sc.duration == 1.0
    assert sc.parameters == {"kind": "pmsm", "duration": 1.0, "seed": 3, "machine_overrides": ""}
    assert sc.nodes["plant"].config["seed"] == 3


@pytest.mark.parametrize("bad, words", [
    ({"kind": "bldc"}, ("kind", "bldc", "dc, induction, pmsm")),
    ({"duration": -1.0}, ("duration", "-1.0")),
    ({"duration": float("nan")}, ("duration",)),
    ({"machine_overrides": '{"paramters": {"J": 1e-4}}'}, ("machine_overrides", "paramters")),
    ({"machine_overrides": "{parameters: [1"}, ("machine_overrides", "not valid JSON/YAML")),
])
def test_bad_parameters_are_refused_by_name(bad, words):
    with pytest.raises(RigError) as exc:
        scenarios.make("diagnosis_excitation", **bad)
    msg = str(exc.value)
    assert "diagnosis_excitation" in msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("kind", KINDS)
def test_the_bench_nominal_scenario_is_diagnosis_excitation(kind):
    if kind == "dc":
        nominal = {"parameters": {"J": 8.1e-5, "B": 3.0e-4}}
    elif kind == "induction":
        nominal = {"parameters": {"Rs": 4.0, "Rr": 3.2}}
    else:
        nominal = {"parameters": {"psi_pm": 0.30}}
    ovr = json.dumps(nominal)
    sc = bench.excitation_scenario(kind, nominal, 7, 3.0)
    assert sc == scenarios.make("diagnosis_excitation", kind=kind, duration=3.0, seed=7, machine_overrides=ovr)
    assert sc.describe()["scenario"] == "diagnosis_excitation"
    assert sum(s.master for s in sc.stages()) == 1     # every node's stage takes its config
    # the benchmark's machine per kind is the scenario's rig's
    assert sc.nodes["plant"].config["machine"] == bench.MACHINE_FILES[kind]
    # the nominal model in every node that loads the machine, and only there
    for name, ns in sc.nodes.items():
        if "machine" in ns.config:
            assert ns.config["machine_overrides"] == ovr, name
        else:
            assert "machine_overrides" not in ns.config, name
    assert sc.describe()["machine"]["parameters"][next(iter(nominal["parameters"]))] == \
        next(iter(nominal["parameters"].values()))
    plant, ctrl = sc.nodes["plant"].config, sc.nodes["controller"].config
    if kind == "induction":   # a plain T circuit at reduced flux, constant parameters
        assert (plant["thermal"], plant["deep_bar"]) == (False, False)
        assert ctrl["estimator"] == "none" and ctrl["imr_rated"] == scenarios.DIAGNOSIS_IM_IMR
    if kind == "pmsm":        # the ideal machine
        assert (plant["harmonics"], plant["cogging"]) == (False, False)
    sp, ld = scenarios.diagnosis_excitation_profiles(kind, 3.0)
    assert json.loads(sc.nodes["scenario"].config["speed_profile"]) == sp
    assert json.loads(sc.nodes["scenario"].config["load_profile"]) == ld


@pytest.mark.parametrize("kind", KINDS)
def test_profiles_reverse_and_step_the_load_both_ways_and_repeat(kind):
    sp, ld = scenarios.diagnosis_excitation_profiles(kind, 2.0)
    w = Profile.parse(sp, "speed")
    T = Profile.parse(ld, "load")
    speeds = [w.value(0.01 * k) for k in range(201)]
    loads = [T.value(0.01 * k) for k in range(201)]
    assert min(speeds) < 0 < max(speeds) and min(loads) < 0 < max(loads)
    # 3 s: the 2 s pattern twice, the repetition 1 ms after the first's end
    sp3, ld3 = scenarios.diagnosis_excitation_profiles(kind, 3.0)
    n = len(sp["points"])
    assert len(sp3["points"]) == 2 * n and len(ld3["points"]) == 2 * len(ld["points"])
    assert sp3["points"][n] == [scenarios.DIAGNOSIS_PERIOD + 1e-3, 0.0]
    w3 = Profile.parse(sp3, "speed")
    assert [w3.value(2.0 + t) for t in (0.5, 1.1, 1.5)] == [w.value(t) for t in (0.5, 1.1, 1.5)]
