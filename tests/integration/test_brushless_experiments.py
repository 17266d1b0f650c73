"""Seed 001's brushless-motor parts on the PMSM rig (issue 4): experiment 5, the STR (9.4) and
MRAS (9.5)-(9.9) identifiers of L and K_e over load and speed (Figs. 9-2..9-5), and the
voltage-/current-model sensorless angle estimators (9.16)-(9.23) open loop beside the encoder.
Findings from composed runs; the two estimator nodes as real processes give the composed
samples.

Measured (composed, 1 s runs, ideal inverter, identifiers from L +30 %, K_e -20 %; mean of the
last 0.2 s): at 1000 r/min and i_q = 13 A both within 0.02 %; at 250 r/min and 2.7 A the STR
-3.0 % on L, the MRAS (fixed gains) +5.0 % (still converging); with 0.5 us dead time and the
commanded voltage the K_e error grows as the speed falls (docs/pmsm.md, experiment 5).
"""

import pytest

from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph
from drive_rig.scenarios import EXECUTABLES, NodeSpec, Scenario
from tests.rigcli import HANG_S


def _ident(tmp_path, name, **kw):
    sc = scenarios.make("pmsm_identification", **kw)
    run_composed(sc, tmp_path / name)
    return analyse(sc, tmp_path / name)["metrics"]["pmsm_identification"]


@pytest.mark.slow
def test_exp5_identifiers_converge_and_their_error_grows_at_light_load_and_low_speed(tmp_path):
    heavy = _ident(tmp_path, "heavy", speed=104.72, load=7.46, duration=0.6)
    light = _ident(tmp_path, "light", speed=26.18, load=1.49, duration=0.6)
    assert heavy["i_q_ref"] == pytest.approx(13.0, rel=0.03)       # the seed's heavy load
    for key in ("ident_str", "ident_mras"):
        h, lt = heavy[key], light[key]
        assert h["L_initial"] == pytest.approx(1.3 * heavy["L_true"], rel=1e-6)
        assert abs(h["L_error_pct"]) < 0.5 and abs(h["Ke_error_pct"]) < 0.5, (key, h)
        assert abs(lt["L_error_pct"]) > 3 * abs(h["L_error_pct"]), (key, lt, h)
    # the least squares normalise the weak excitation; the MRAS's fixed gains do not
    assert abs(light["ident_str"]["L_error_pct"]) < 5.0
    assert abs(light["ident_str"]["Ke_error_pct"]) < 0.5
    assert 0.5 < abs(light["ident_mras"]["Ke_error_pct"]) < 5.0
    assert light["ident_mras"]["t_L_2pct"] != light["ident_mras"]["t_L_2pct"] or \
        light["ident_mras"]["t_L_2pct"] > 3 * heavy["ident_mras"]["t_L_2pct"]


@pytest.mark.slow
def test_exp5_dead_time_with_the_commanded_voltage_biases_ke_most_at_low_speed(tmp_path):
    """The seed's Fig. 9-5 ("the estimation error of the EMF coefficient is larger ...
    particularly in low-speed range") and its remedy ("the voltage calculation should be more
    precise by taking into account the turn-on and turn-off time")."""
    kw = dict(load=7.46, duration=0.5, dead_time=0.5e-6)
    low = _ident(tmp_path, "low", speed=52.36, voltage="commanded", **kw)
    high = _ident(tmp_path, "high", speed=209.44, voltage="commanded", **kw)
    applied = _ident(tmp_path, "applied", speed=52.36, voltage="applied", **kw)
    for key in ("ident_str", "ident_mras"):
        assert abs(low[key]["Ke_error_pct"]) > 3.0 * abs(high[key]["Ke_error_pct"]) > 0.3, key
        assert abs(applied[key]["Ke_error_pct"]) < 1.0, key      # the applied voltage: no such bias


def test_sensorless_estimators_lock_during_start_up_and_track_the_encoder(tmp_path):
    sc = scenarios.make("pmsm_sensorless_estimation", duration=0.6, t_ramp=0.3)
    run_composed(sc, tmp_path / "sl")
    m = analyse(sc, tmp_path / "sl")["metrics"]["pmsm_sensorless"]
    a_e = 4 * 100.0 / 0.3                       # electrical acceleration of the ramp [rad/s^2]
    lag = a_e / 200.0 ** 2                      # voltage model: a / omega_n^2 (type-2 PLL)
    for key, r in m.items():
        assert abs(r["initial_error"]) == pytest.approx(1.5, abs=0.05)
        assert r["lock_speed"] < 15.0, (key, r)
        assert r["steady_rms_error"] < 0.005 and abs(r["speed_mean_error"]) < 0.05, (key, r)
    assert m["sensorless_voltage_model"]["ramp_mean_error"] == pytest.approx(-lag, rel=0.2)
    # the current model's type-2 speed correction: no lag under a constant acceleration
    assert abs(m["sensorless_current_model"]["ramp_mean_error"]) < 0.1 * lag


@pytest.mark.integration
def test_brushless_nodes_in_the_graph_give_the_composed_samples(tmp_path):
    """Both estimator nodes as real processes in one PMSM graph (identifier on the commanded
    voltage, so its lag-1 input from the controller is exercised too)."""
    base = scenarios.make("pmsm_identification", duration=0.1, voltage="commanded", dead_time=0.5e-6)
    nodes = dict(base.nodes)
    nodes["brushless_sensorless"] = NodeSpec(
        "drive_estimators", "brushless_sensorless", EXECUTABLES[("drive_estimators", "brushless_sensorless")],
        config={"dt": base.nodes["plant"].config["dt"], "theta0": 1.0})
    sc = Scenario(name=base.name, title=base.title, duration=base.duration, nodes=nodes,
                  parameters=base.parameters, analysis=base.analysis)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    for key in ("ident_str", "ident_mras", "sensorless_voltage_model", "sensorless_current_model"):
        assert rec.has(key), key
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("ident_str", "x"), ("ident_str", "y"), ("ident_mras", "x"),
                                 ("ident_mras", "y"), ("sensorless_voltage_model", "x"),
                                 ("sensorless_current_model", "y"), ("shaft", "velocity")],
                                tolerance=1e-12)
    assert report.ok, str(report)


def _closed(tmp_path, est, name=None, **kw):
    sc = scenarios.make("pmsm_sensorless_speed_step", estimator=est, **kw)
    run_composed(sc, tmp_path / (name or est))
    return analyse(sc, tmp_path / (name or est))["metrics"]["pmsm_sensorless"][f"sensorless_{est}"]


@pytest.mark.slow
def test_speed_loop_closed_on_the_sensorless_estimate_holds_a_current_limited_step(tmp_path):
    """Issue 4: the FOC on the estimate (angle_source), encoder for verification only; ramp to
    100 rad/s, load, then the step 100 -> 250 rad/s that holds i_q* at the current limit. Both
    estimators carry it: the voltage model (type-2 PLL, a / omega_n^2 ~ 1 rad at the limit's
    acceleration) and the current model with its type-2 speed correction designed for that
    acceleration (0.1 rad peak); the first-order tuning of (9.23) (K_omega = 100/s, K_theta =
    200/s, the earlier default) loses lock on the same step: its speed lags by a / K_omega,
    the controller keeps the current at the limit and the estimate falls into w_M ~ w cos D."""
    m = {est: _closed(tmp_path, est) for est in ("voltage_model", "current_model")}
    for est, r in m.items():            # ramp, load, current-limited step: both hold
        assert abs(r["loop_speed_mean_error"]) < 0.05 and r["steady_rms_error"] < 0.005, (est, r)
        assert r["ramp_max_error"] < 0.2, (est, r)
        assert r["step_to"] == 250.0 and r["step_current_limited_s"] > 0.005, (est, r)
        assert r["step_overshoot_pct"] < 20.0, (est, r)
        assert abs(r["final_speed_error"]) < 0.25 and r["final_rms_angle_error"] < 0.005, (est, r)
    vm, cm = m["voltage_model"], m["current_model"]
    assert cm["step_max_angle_error"] < 0.1 < vm["step_max_angle_error"] < 1.0, (cm, vm)
    old = _closed(tmp_path, "current_model", "old", cm_gains='{"K_theta": 200, "K_omega": 100, "K_omega_i": 0}')
    assert old["final_rms_angle_error"] > 0.5 and abs(old["final_speed_error"]) > 20.0, old


@pytest.mark.slow
def test_closed_loop_parameter_robustness_of_the_two_models(tmp_path):
    """Seed 001: "the second method has robust control characteristics against the motor
    parameter variation". With the loop closed and L 25 % high the voltage model loses the
    start-up (its estimate runs away at standstill, the rotor is driven backwards) while the
    current model holds lock through the whole run; a K_E 10 % low keeps the
    current model locked but its speed, from the EMF magnitude, is then K_E / K^_E off (the
    voltage model's PLL uses only the EMF direction: unaffected)."""
    vm = _closed(tmp_path, "voltage_model", "vm_L", L_factor=1.25)
    cm = _closed(tmp_path, "current_model", "cm_L", L_factor=1.25)
    assert abs(vm["loop_speed_mean_error"]) > 50.0, vm
    assert abs(cm["loop_speed_mean_error"]) < 0.1 and cm["step_max_angle_error"] < 0.5, cm
    assert abs(cm["final_speed_error"]) < 0.5 and cm["final_rms_angle_error"] < 0.05, cm
    ke = _closed(tmp_path, "current_model", "cm_Ke", Ke_factor=0.9)
    assert ke["step_max_angle_error"] < 0.5 and ke["final_rms_angle_error"] < 0.3, ke
    assert ke["loop_speed_mean_error"] == pytest.approx(-0.1 * 100.0 / 1.0, rel=0.15), ke


@pytest.mark.integration
def test_sensorless_speed_loop_in_the_graph_gives_the_composed_samples(tmp_path):
    """The loop closed on the current-model estimate with the controller and the estimator as
    real ROS processes (the lag-1 estimate input crosses the graph)."""
    sc = scenarios.make("pmsm_sensorless_speed_step", estimator="current_model", duration=0.1)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("sensorless_current_model", "x"), ("sensorless_current_model", "y"),
                                 ("voltage_command", "x"), ("shaft", "velocity")], tolerance=1e-12)
    assert report.ok, str(report)
    sh = rec.topic("shaft")
    assert sh.velocity[-1] > 5.0            # started on the estimate, following the ramp
