"""Seed 001 Fig. 9-16 under seed 000's sensorless IRFOC (issue 6): the steady speed error
against load, tuned and with the plant's rotor resistance 30 % above the controller's, as
composed runs of the named scenario im_speed_accuracy (a small grid)."""

from __future__ import annotations

import pytest

from drive_core.errors import ParameterError
from drive_rig import scenarios
from drive_rig.speed_accuracy import speed_accuracy_grid


def test_scenario_validates_its_parameters():
    sc = scenarios.make("im_speed_accuracy", Rr_factor=1.3)
    assert '"Rr": 5.866' in sc.nodes["plant"].config["machine_overrides"]
    assert sc.nodes["controller"].config.get("machine_overrides", "") == ""     # the model keeps its Rr
    assert sc.nodes["controller"].config["estimator"] == "none"
    assert sc.duration == pytest.approx(1.0 + 4 * 0.6)
    with pytest.raises(ParameterError, match="loads"):
        scenarios.make("im_speed_accuracy", loads=[])
    with pytest.raises(ParameterError, match="t_start"):
        scenarios.make("im_speed_accuracy", t_start=0.3)
    with pytest.raises(ParameterError, match="Rr_factor"):
        scenarios.make("im_speed_accuracy", Rr_factor=0.0)


@pytest.mark.slow
def test_irfoc_speed_accuracy_tuned_and_detuned(tmp_path):
    res = speed_accuracy_grid(speeds_rpm=(1000.0,), loads=(0.0, 6.7), t_level=0.6, tmp=tmp_path)
    tuned = res[(1.0, 1000.0)]["levels"]
    hot = res[(1.3, 1000.0)]["levels"]
    for r in tuned:
        assert abs(r["error_pct"]) < 0.05                 # tuned: 0.0001 % at no load, 0.03 % at rated load
    assert abs(hot[0]["error_pct"]) < 0.05                # no load: no slip, no error (-0.02 %)
    # the hot rotor slips more than the model thinks: -1.11 % at rated load (docs: -1.13 %)
    assert hot[1]["error_pct"] == pytest.approx(-1.11, abs=0.1)
    for r in tuned + hot:                                 # ... and the simulated motor does not see it
        assert abs(r["estimate_error_rpm"]) < 1.0
