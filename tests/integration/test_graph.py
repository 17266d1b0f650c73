"""Topic-level tests: real node processes, each run in its own ROS_DOMAIN_ID, localhost only.

Every assertion is on what crossed the topics (the recorded bag), never on a core's state.
"""

import signal

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration


def _statuses(rec):
    st = rec.topic("protection_status")
    return [s for arr in st.status for s in arr]


@pytest.fixture(scope="module")
def speed_step_graph(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("speed_step")
    sc = scenarios.make("speed_step", duration=0.25)
    g = run_graph(sc, tmp / "bag", log_dir=tmp / "logs", timeout=HANG_S)
    return sc, g, tmp


def test_speed_reaches_reference_and_nothing_is_lost(speed_step_graph):
    sc, g, tmp = speed_step_graph
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp / "bag")
    shaft = rec.topic("shaft")
    final = np.mean(shaft.velocity[shaft.t > 0.2])
    assert final == pytest.approx(200.0, rel=0.01)
    # one sample per period on every lockstep topic, stamps k * dt exactly
    n = int(round(sc.duration / 1e-4)) + 1
    for key in ("phase_currents", "phase_voltages", "shaft", "clock", "voltage_command",
                "current_reference", "protection_limits", "load_torque_estimate"):
        topic = rec.topic(key)
        assert len(topic.t_ns) == n, key
        assert np.array_equal(topic.t_ns, np.arange(n) * 100_000), key
    assert rec.description["scenario"] == "speed_step"
    assert rec.description["machine"]["parameters"]["Kt"] == pytest.approx(0.797841)


def test_graph_and_composed_runs_give_the_same_signals(speed_step_graph, tmp_path):
    sc, g, tmp = speed_step_graph
    run_composed(sc, tmp_path / "composed")
    a, b = read_bag(tmp / "bag"), read_bag(tmp_path / "composed")
    report = compare_recordings(a, b, [("phase_currents", "x"), ("phase_voltages", "x"),
                                       ("shaft", "velocity"), ("shaft", "position"),
                                       ("voltage_command", "x"), ("current_reference", "x"),
                                       ("protection_limits", "x"), ("load_torque_estimate", "torque_z"),
                                       ("speed_reference", "velocity")], tolerance=1e-12)
    assert report.ok, str(report)


def test_replay_reproduces_the_recorded_estimator_output(speed_step_graph, tmp_path):
    from drive_rig.replay import replay

    sc, g, tmp = speed_step_graph
    summary = replay(tmp / "bag", run_nodes=["load_torque_observer"], out=tmp_path / "replayed",
                     log_dir=tmp_path / "logs")
    assert "recorder: complete" in summary, summary
    live, again = read_bag(tmp / "bag"), read_bag(tmp_path / "replayed")
    report = compare_recordings(live, again, [("load_torque_estimate", "torque_z"),
                                              ("load_torque_estimate", "force_z")], tolerance=0.0)
    assert report.ok, str(report)
    assert len(again.topic("load_torque_estimate").t) == len(live.topic("load_torque_estimate").t)


def test_protection_trips_on_sustained_overload_and_not_on_a_short_one(tmp_path):
    sustained = scenarios.make("overload", duration=1.2)
    g = run_graph(sustained, tmp_path / "sustained", log_dir=tmp_path / "l1", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report
    rec = read_bag(tmp_path / "sustained")
    lim = rec.topic("protection_limits")
    rated = rec.description["machine"]["rated"]["I"]
    assert np.any(lim.x <= rated * 1.0001), "sustained overload did not trip the energy meter"
    assert any(s["level"] >= 1 for s in _statuses(rec))
    # the current went above rated before the trip: the meter allowed the transient
    cur = rec.topic("phase_currents")
    assert np.max(np.abs(cur.x)) > 1.1 * rated

    short = scenarios.make("repeated_overload", duration=0.6, period=1.0, width=0.1)
    g = run_graph(short, tmp_path / "short", log_dir=tmp_path / "l2", timeout=HANG_S)
    rec = read_bag(tmp_path / "short")
    lim = rec.topic("protection_limits")
    assert np.all(lim.x > rated * 1.0001), "one short overload must not trip"
    assert np.max(np.abs(rec.topic("phase_currents").x)) > 1.1 * rated


def test_watchdog_puts_the_rig_in_safe_state_when_the_controller_dies(tmp_path):
    sc = scenarios.make("speed_step", duration=2.0, speed=150.0)
    # the controller process crashes (SIGKILL, by its own hand so that it happens in the
    # run and not during discovery on a loaded machine) at t = 0.5 s
    g = run_graph(sc, tmp_path / "bag", log_dir=tmp_path / "logs", timeout=HANG_S,
                  node_overrides={"controller": {"kill_at": 0.5}})
    assert g.returncodes["controller"] == -signal.SIGKILL
    rec = read_bag(tmp_path / "bag")
    statuses = _statuses(rec)
    errors = [s for s in statuses if s["level"] == 2]
    assert errors, "the supervisor never reported the silent controller"
    assert "voltage_command" in errors[0]["message"] or "controller" in errors[0]["message"]
    lim = rec.topic("protection_limits")
    t_trip = lim.t[np.argmax(lim.y < 0.5)]
    assert np.any(lim.y < 0.5) and t_trip < sc.duration
    cur, volt = rec.topic("phase_currents"), rec.topic("phase_voltages")
    late = cur.t > t_trip + 0.02
    # gates blocked, no current: the terminals show the back-EMF, never more than it
    omega_late = np.interp(volt.t[volt.t > t_trip + 0.02], rec.topic("shaft").t, rec.topic("shaft").velocity)
    assert np.all(np.abs(volt.x[volt.t > t_trip + 0.02]) <= 0.7978 * np.abs(omega_late) + 5.0)
    assert late.any()
    assert np.max(np.abs(cur.x[late])) < 0.05, "armature current did not go to zero (safe state)"
    shaft = rec.topic("shaft")
    w_trip = np.interp(t_trip, shaft.t, shaft.velocity)
    assert shaft.velocity[-1] < w_trip, "with zero torque the shaft must coast down"


def test_nan_command_is_refused_and_trips_the_protection(tmp_path):
    sc = scenarios.make("speed_step", duration=0.2)
    g = run_graph(sc, tmp_path / "bag", log_dir=tmp_path / "logs", timeout=HANG_S,
                  node_overrides={"controller": {"inject_nan_at": 0.1}})
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "bag")
    errors = [s for s in _statuses(rec) if s["level"] == 2]
    assert errors and ("NaN" in errors[0]["message"] or "non-finite" in errors[0]["message"])
    volt = rec.topic("phase_voltages")
    cur = rec.topic("phase_currents")
    after = cur.t > 0.13
    assert np.all(np.isfinite(volt.x)), "a NaN reached the machine terminals"
    assert np.max(np.abs(cur.x[after])) < 0.05
    assert "refused" in (tmp_path / "logs" / "plant.log").read_text()
