"""Profiles, the stage protocol's parameter handling, topics and scenario building."""

import pytest

from drive_core.errors import ParameterError
from drive_core.profiles import Profile
from drive_core.stage import InputSpec, ParamSpec, Stage
from drive_core.topics import TOPICS, topic_name


def test_profiles_evaluate():
    assert Profile.parse(3.0).value(10) == 3.0
    step = Profile.parse({"kind": "step", "t0": 0.1, "before": 1.0, "after": 2.0})
    assert step.value(0.0999) == 1.0 and step.value(0.1) == 2.0
    ramp = Profile.parse('{"kind": "ramp", "t0": 1, "t1": 3, "v0": 0, "v1": 10}')
    assert ramp.value(0) == 0 and ramp.value(2) == pytest.approx(5) and ramp.value(9) == 10
    steps = Profile.parse({"kind": "steps", "points": [[0, 1], [1, 5]]})
    assert steps.value(0.5) == 1 and steps.value(1.5) == 5
    pwl = Profile.parse({"kind": "pwl", "points": [[0, 0], [2, 4]]})
    assert pwl.value(1) == pytest.approx(2) and pwl.value(5) == 4
    pulses = Profile.parse({"kind": "pulses", "t0": 1, "period": 1, "width": 0.25, "low": 0,
                            "high": 3, "count": 2})
    assert [pulses.value(t) for t in (0.5, 1.1, 1.5, 2.1, 3.1)] == [0, 3, 0, 3, 0]
    sine = Profile.parse({"kind": "sine", "t0": 1.0, "offset": 0.5, "amplitude": 2.0,
                          "frequency": 4.0, "phase": 0.0})
    assert sine.value(0.5) == 0.5 and sine.value(1.0) == 0.5
    assert sine.value(1.0625) == pytest.approx(2.5) and sine.value(1.1875) == pytest.approx(-1.5)


@pytest.mark.parametrize("bad, words", [
    ('{"kind": "wobble"}', "kind must be one of"),
    ('{"kind": "step", "t0": 1}', "needs 'before'"),
    ('{"kind": "ramp", "t0": 2, "t1": 1, "v0": 0, "v1": 1}', "t1 > t0"),
    ('{"kind": "constant", "value": NaN}', "finite"),
    ('{"kind": "steps", "points": [[1, 0], [0, 1]]}', "strictly increasing"),
    ("not json", "not valid JSON"),
    ('{"kind": "constant", "value": 1, "extra": 2}', "unknown key"),
    ('{"kind": "sine", "t0": 0, "offset": 0, "amplitude": 1, "frequency": -1, "phase": 0}', "frequency >= 0"),
])
def test_profiles_reject_bad_specs(bad, words):
    with pytest.raises(ParameterError, match=words):
        Profile.parse(bad, "speed_profile")


class _Echo(Stage):
    name = "echo"
    PARAMS = (ParamSpec("gain", 2.0, "gain"), ParamSpec("flag", True, "flag"))
    INPUTS = (InputSpec("phase_currents"), InputSpec("protection_limits", lag=1),
              InputSpec("voltage_command", optional=True))
    OUTPUTS = ("current_reference",)

    def step(self, k, t_ns, inputs):
        return {"current_reference": {"x": self.config["gain"] * inputs["phase_currents"]["x"]}}


def test_stage_config_defaults_types_and_errors():
    s = _Echo({"gain": 3})
    assert s.config["gain"] == 3.0 and s.config["flag"] is True and s.dt_ns == 100_000
    with pytest.raises(ParameterError, match="unknown parameter"):
        _Echo({"gian": 1.0})
    with pytest.raises(ParameterError, match="expected float"):
        _Echo({"gain": "big"})
    with pytest.raises(ParameterError, match="must be > 0"):
        _Echo({"dt": 0.0})


def test_stage_missing_respects_lag_and_optional():
    s = _Echo()
    assert s.missing(0, {}) == ["phase_currents"]          # lagged input not needed at k = 0
    assert s.missing(1, {"phase_currents": {}}) == ["protection_limits"]
    assert s.missing(1, {"phase_currents": {}, "protection_limits": {}}) == []


def test_topic_names_follow_the_contract():
    assert topic_name("phase_currents") == "/rig/plant/phase_currents"
    assert topic_name("shaft", "/bench2") == "/bench2/plant/shaft"
    assert topic_name("clock", "/other") == "/clock"
    assert TOPICS["load_torque_command"].name() == "/rig/load/torque_command"
    assert TOPICS["speed_reference"].msg_type == "sensor_msgs/msg/JointState"


def test_scenarios_build_and_reject_unknown_parameters():
    from drive_rig import scenarios

    for name in scenarios.names():
        sc = scenarios.make(name)
        assert "plant" in sc.nodes and sc.duration > 0
        stages = sc.stages()
        assert sum(s.master for s in stages) == 1
    sc = scenarios.make("speed_step", speed="123.5")
    assert '"after": 123.5' in sc.nodes["scenario"].config["speed_profile"]
    with pytest.raises(ParameterError, match="unknown parameter"):
        scenarios.make("speed_step", sped=1)
    with pytest.raises(ParameterError, match="unknown scenario"):
        scenarios.make("nope")
    with pytest.raises(ParameterError, match="must be float"):
        scenarios.make("speed_step", speed="[1]")


def test_pmsm_load_machine_emulates_a_periodic_disturbance():
    """issue 4: the torque-controlled DC load machine applies a commanded periodic load."""
    import numpy as np

    from drive_rig import scenarios
    from drive_rig.composed import ComposedRun

    sc = scenarios.make("pmsm_speed_step", duration=0.4, load_ripple=1.0, load_ripple_hz=10.0,
                        harmonics=False, cogging=False)
    got = {"cmd": [], "w": []}

    def sink(key, t, v):
        if key == "load_torque_command":
            got["cmd"].append((t * 1e-9, v["torque_z"]))
        elif key == "shaft":
            got["w"].append((t * 1e-9, v["velocity"]))

    ComposedRun(sc.stages()).run(sc.duration, sink=sink)
    t, cmd = np.array(got["cmd"]).T
    late = t > 0.2
    assert np.max(cmd[late]) == pytest.approx(1.9 + 1.0, abs=1e-3)
    assert np.min(cmd[late]) == pytest.approx(1.9 - 1.0, abs=1e-3)
    tw, w = np.array(got["w"]).T
    sel = tw > 0.2
    # the speed carries the 10 Hz disturbance the speed loop rejects only in part
    ww = w[sel] - np.mean(w[sel])
    f = np.fft.rfftfreq(len(ww), np.mean(np.diff(tw[sel])))
    spec = np.abs(np.fft.rfft(ww * np.hanning(len(ww))))
    assert abs(f[np.argmax(spec[1:]) + 1] - 10.0) < 2.6
