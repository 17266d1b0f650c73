"""The robust-motion and instantaneous-speed stages in composed runs of their named
scenarios (dob_load_step, instantaneous_speed): findings read back from the bags."""

from __future__ import annotations

import pytest

from drive_core.errors import ParameterError
from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.experiment import run_composed


def _findings(tmp_path, name, **params):
    sc = scenarios.make(name, **params)
    bag = tmp_path / f"{name}-{len(list(tmp_path.iterdir()))}"
    run_composed(sc, bag)
    return analyse(sc, bag)


@pytest.mark.slow
def test_dob_load_step_rejects_the_load_several_times_better(tmp_path):
    on = _findings(tmp_path, "dob_load_step", duration=0.2)["metrics"]["dob"]
    off = _findings(tmp_path, "dob_load_step", duration=0.2, dob_feedback=False)["metrics"]["dob"]
    assert abs(on["speed_before"] - 200.0) < 0.5 and abs(on["speed_end"] - 200.0) < 1.0
    assert off["dip_from_before"] > 4.0 * on["dip_from_before"]
    # the recorded estimate is the torque balance of eq. (9.38): load + friction
    assert on["T_dis_before"] == pytest.approx(on["friction_before"], abs=0.02)
    assert on["T_dis_after"] == pytest.approx(on["expected_after"], abs=0.03)


@pytest.mark.slow
def test_instantaneous_speed_scenario_resolves_what_counting_cannot(tmp_path):
    m = _findings(tmp_path, "instantaneous_speed", duration=0.3, t_load=0.2)["metrics"]["instantaneous_speed"]
    for r in m["windows"]:
        assert r["count_T2"] > 10 * r["observer"]
        assert r["observer"] < r["count_T1"]
        assert r["mean_observer"] == pytest.approx(r["mean_count_T1"], abs=0.5)


def test_stage_rejects_unknown_settings():
    from drive_control.robust_motion_stage import RobustMotionStage

    with pytest.raises(ParameterError, match="unknown setting"):
        RobustMotionStage({"settings": '{"gain": 1}'})
    assert RobustMotionStage({"controller": "str"}).OUTPUTS[-1] == "speed_estimate"


@pytest.mark.slow
def test_str_inertia_scenario_identifies_three_times_the_nominal_inertia(tmp_path):
    m = _findings(tmp_path, "str_inertia", duration=0.6)["metrics"]["str"]
    assert m["J_end"] == pytest.approx(m["J_plant"], rel=0.05)
    assert m["t_within_5pc"] < 0.45
