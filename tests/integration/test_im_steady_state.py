"""Seed 000 section VI.B (Fig. 10) on the induction-motor rig, time-scaled and shortened.

``im_steady_state`` at 1000 r/min and half rated load with both thermal capacitances (plant
and estimator) divided by 1000: 4 s of simulated time are 4000 s of heating. Without the
thermal model in the estimator the speed drifts below the target as the rotor heats; with
it the estimator's temperatures follow the plant's and the speed stays on target.
"""

import pytest

from drive_rig.experiment import run_experiment

pytestmark = pytest.mark.integration

SHORT = {"thermal_time_scale": 1000.0, "duration": 4.0}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("im_steady_state")
    out = {}
    for th in (True, False):
        res = run_experiment("im_steady_state", {**SHORT, "thermal_model": th}, mode="composed",
                             out=base / f"thermal_{th}", plot=False, progress=False)
        out[th] = res.findings["metrics"]["im_steady_state"]
    return out


def test_without_thermal_model_the_speed_drifts_as_the_motor_heats(runs):
    d = runs[False]
    assert d["T_rotor_end"] > 45.0                      # the plant heats (20 degC ambient)
    assert d["T_rotor_est_end"] == pytest.approx(20.0)  # the estimator does not know
    assert d["error_end_rpm"] < -2.0                     # below the target, as in Fig. 10


def test_with_thermal_model_no_drift_and_temperatures_follow(runs):
    d, cold = runs[True], runs[False]
    # (the 50 ms speed windows of this short run resolve 1.2 r/min; the end is a mean of 4)
    assert abs(d["error_end_rpm"]) < 0.5
    assert abs(d["error_end_rpm"]) < 0.2 * abs(cold["error_end_rpm"])
    assert d["T_stator_est_end"] == pytest.approx(d["T_stator_end"], abs=2.0)
    assert d["T_rotor_est_end"] == pytest.approx(d["T_rotor_end"], abs=2.0)
