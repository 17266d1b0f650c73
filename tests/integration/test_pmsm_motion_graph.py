"""Seed 001 §9.4 on the PMSM as a ROS graph (issue 6): the robust_motion_controller node drives
the PMSM through the FOC's current loop (DOB on the instantaneous speed observer's speed) and
gives the composed run's samples bit for bit."""

import pytest

from drive_rig import scenarios
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration


def test_pmsm_dob_on_the_observer_speed_graph_equals_composed(tmp_path):
    sc = scenarios.make("pmsm_dob_observer_speed", duration=0.25, t_load=0.2)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("phase_currents", "x"), ("shaft", "position"), ("voltage_command", "y"),
                                 ("current_reference", "y"), ("disturbance_estimate", "torque_z"),
                                 ("speed_estimate", "x")], tolerance=0.0)
    assert report.ok, str(report)
    assert rec.topic("speed_estimate").x[-1] > 80.0      # at speed, under the load
