"""The IM self-commissioning (seed 001 Fig. 9-8) as ROS nodes: the ``im_identification``
node drives the ``im_plant`` node through the topics; the recording equals the composed
run's sample for sample and carries the identified circuit."""

import pytest

from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph
from tests.rigcli import HANG_S

FAST = {"repeats": 3, "t_ramp": 0.25, "t_settle_noload": 0.3, "t_settle_locked": 0.3,
        "dc_tolerance": 4e-3, "t_dc_check": 0.04, "t_dc_record": 0.02}


@pytest.mark.integration
def test_identification_node_in_the_graph_gives_the_composed_result(tmp_path):
    sc = scenarios.make("im_identification", duration=2.6, **FAST)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    found = analyse(sc, tmp_path / "graph")
    assert found["ok"], found["lines"]
    assert max(abs(e) for e in found["metrics"]["im_identification"]["error"].values()) < 5e-3
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(read_bag(tmp_path / "graph"), read_bag(tmp_path / "composed"),
                                [("voltage_command", "y"), ("phase_currents", "y"), ("shaft", "position")],
                                tolerance=0.0)
    assert report.ok, str(report)
    composed = analyse(sc, tmp_path / "composed")["metrics"]["im_identification"]
    assert found["metrics"]["im_identification"]["identified"] == composed["identified"]
