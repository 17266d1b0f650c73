"""Seed 000 §VI.C (Fig. 11), issue 3 experiment 3: the acceleration test's speed measurement,
its ``breakaway`` parameter, and the finding that the static friction of the simulated motor
matters only with the seed's plain-PI load-torque adaptation.

Unit tests: :func:`drive_rig.im_analysis.smooth_speed` (least-squares slope of the encoder
angle) resolves the speed far below the 1024-count step, without lag on a ramp; the scenario
puts the breakaway torque into the plant and the controller's model. The integration test
runs ``im_acceleration`` composed (0.8 s each: the start of the ramp, where the breakaway is)
and asserts on the findings the analysis computes from the bags.
"""

import json
import math

import numpy as np
import pytest

from drive_core.errors import ParameterError
from drive_rig import scenarios
from drive_rig.experiment import run_experiment
from drive_rig.im_analysis import RPM, smooth_speed

COUNT = 2.0 * math.pi / 1024          # the IM rig's encoder step [rad]
DT = 2e-4


def _encoder(w0, alpha, t_end=1.0):
    """Angle of a shaft at ``w0`` [rad/s] accelerating at ``alpha`` [rad/s^2], sampled every DT
    and floored to the encoder count; returns (t, counted angle, true speed)."""
    t = np.arange(0.0, t_end, DT)
    theta = w0 * t + 0.5 * alpha * t ** 2
    return t, np.floor(theta / COUNT) * COUNT, w0 + alpha * t


@pytest.mark.parametrize("w0, alpha, rms_max", [(1000 * RPM, 0.0, 0.1),    # held at 1000 r/min
                                                (5.0, 80.5, 0.4)])          # Fig. 11's ramp
def test_smooth_speed_resolves_below_the_encoder_step_without_lag(w0, alpha, rms_max):
    t, theta, w_true = _encoder(w0, alpha)
    w = smooth_speed(t, theta, np.zeros_like(t), window=0.02)
    h = 50                                               # half window: 10 ms at 200 us
    err = (w[h:-h] - w_true[h:-h]) / RPM
    assert abs(float(np.mean(err))) < 0.05              # no lag on the ramp (symmetric fit)
    assert float(np.sqrt(np.mean(err ** 2))) < rms_max
    # the end-point difference over the same window takes the count error twice: > 1 r/min
    w_diff = (theta[2 * h:] - theta[:-2 * h]) / (t[2 * h:] - t[:-2 * h])
    assert float(np.sqrt(np.mean(((w_diff - w_true[h:-h]) / RPM) ** 2))) > 1.0
    assert np.all(w[:h] == 0.0) and np.all(w[-h:] == 0.0)    # the edges keep w_meas


def test_breakaway_goes_to_the_plant_and_the_controllers_model():
    sc = scenarios.make("im_acceleration", variant="no_static_friction", adaptation="pi", breakaway=0.5)
    for node in ("plant", "controller"):
        assert json.loads(sc.nodes[node].config["machine_overrides"]) == {"parameters": {"T_static": 0.5}}
    gains = json.loads(sc.nodes["controller"].config["gains"])
    assert gains == {"static_friction": False, "load_design": "pi", "load_feedforward": False}
    default = scenarios.make("im_acceleration")
    assert "machine_overrides" not in default.nodes["plant"].config
    with pytest.raises(ParameterError, match="breakaway"):
        scenarios.make("im_acceleration", breakaway=-0.1)


@pytest.fixture(scope="module")
def starts(tmp_path_factory):
    base = tmp_path_factory.mktemp("im_acceleration")
    runs = {("pi", "full"), ("pi", "no_deep_bar"), ("pi", "no_static_friction"),
            ("lead", "full"), ("lead", "no_static_friction")}
    out = {}
    for ad, v in sorted(runs):
        res = run_experiment("im_acceleration", {"variant": v, "adaptation": ad, "breakaway": 0.5,
                                                 "duration": 0.8},
                             mode="composed", out=base / f"{ad}_{v}", plot=False, progress=False)
        out[ad, v] = res.findings["metrics"]["im_acceleration"]
    return out


@pytest.mark.slow    # five composed runs (no ROS processes)
def test_static_friction_matters_only_with_the_seeds_pi_adaptation(starts):
    pi_full, pi_nosf = starts["pi", "full"], starts["pi", "no_static_friction"]
    # the simulated motor without T_static breaks away before the real one and runs ahead
    # until the slow PI has learnt the friction: a deeper dip at the start (seed: "makes
    # the motor oscillate more during starting")
    assert pi_nosf["est_error_max_rpm"] > 2.0 * pi_full["est_error_max_rpm"]
    assert pi_nosf["est_error_max_rpm"] > 4.0
    assert pi_nosf["max_error_start_rpm"] > pi_full["max_error_start_rpm"] + 1.5
    # the designed lead adaptation catches the mismatch within milliseconds and feeds the
    # learnt friction forward: no deeper dip
    lead_full, lead_nosf = starts["lead", "full"], starts["lead", "no_static_friction"]
    assert lead_nosf["est_error_max_rpm"] < 4.0
    assert lead_nosf["max_error_start_rpm"] < lead_full["max_error_start_rpm"] + 0.5
    # the skin effect does not matter at the ramp's slip frequency (about 0.2 Hz: Rr +0.001 %)
    pi_nodb = starts["pi", "no_deep_bar"]
    assert pi_nodb["max_error_start_rpm"] == pytest.approx(pi_full["max_error_start_rpm"], abs=0.2)
    assert pi_nodb["est_error_max_rpm"] == pytest.approx(pi_full["est_error_max_rpm"], abs=0.2)
