"""The induction-motor rig (issue 3) as a ROS graph: sensorless IRFOC reaches its speed, and
the graph and composed runs give the same samples."""

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration

RPM = 2 * np.pi / 60


def test_sensorless_irfoc_graph_reaches_the_reference_and_matches_composed(tmp_path):
    sc = scenarios.make("im_speed_step", duration=0.9)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    shaft = rec.topic("shaft")
    late = shaft.t > 0.75
    # measured (verification) speed, 20 ms encoder window: within 1 % of 1000 r/min
    assert np.mean(shaft.velocity[late]) == pytest.approx(1000 * RPM, rel=0.01)
    est = rec.topic("current_reference").z      # the controller's sensorless estimate
    assert np.mean(est[rec.topic("current_reference").t > 0.75]) == pytest.approx(1000 * RPM, rel=0.01)
    for key in ("phase_currents", "phase_voltages", "temperature_stator", "temperature_rotor"):
        assert rec.has(key), key
    cur = rec.topic("phase_currents")
    assert np.max(np.abs(cur.x + cur.y + cur.z)) < 0.05    # balanced three-phase, isolated star
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("phase_currents", "x"), ("phase_currents", "y"), ("shaft", "velocity"),
                                 ("voltage_command", "x"), ("voltage_command", "z"),
                                 ("current_reference", "z"), ("protection_limits", "x"),
                                 ("temperature_stator", "temperature")], tolerance=1e-12)
    assert report.ok, str(report)
