"""The speed-step graph with its nodes in one container process (drive_rig container).

Topic level: the recorder is a process of its own and sees the container's nodes as the
rig's separate nodes; the bag is the multi-process graph's, sample for sample (both equal
the composed run, which test_graph.py checks for the process graph).
"""

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration

LOCKSTEP = ("phase_currents", "phase_voltages", "shaft", "clock", "voltage_command",
            "current_reference", "protection_limits", "load_torque_estimate")


def test_container_run_records_every_period_and_equals_the_composed_run(tmp_path):
    sc = scenarios.make("speed_step", duration=0.25)
    g = run_graph(sc, tmp_path / "bag", log_dir=tmp_path / "logs", timeout=HANG_S, container=True)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    assert set(g.returncodes) == {"recorder", "container", *sc.nodes}
    assert all(code == 0 for code in g.returncodes.values()), g.returncodes
    rec = read_bag(tmp_path / "bag")
    n = int(round(sc.duration / 1e-4)) + 1
    for key in LOCKSTEP:
        assert np.array_equal(rec.topic(key).t_ns, np.arange(n) * 100_000), key
    # every node of the container reported on /diagnostics under its own name
    names = {s["name"] for arr in rec.topic("diagnostics").status for s in arr}
    assert {f"/{name}" for name in sc.nodes} <= names, names
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("phase_currents", "x"), ("shaft", "velocity"), ("voltage_command", "x"),
                                 ("protection_limits", "x"), ("load_torque_estimate", "torque_z")],
                                tolerance=1e-12)
    assert report.ok, str(report)


def test_container_refuses_a_bad_parameter_naming_the_node(tmp_path):
    """The container itself (started by hand, as ``ros2 run drive_rig container``) exits 2
    with one line naming the node and the parameter; no traceback."""
    import subprocess

    import yaml

    from drive_rig import procs
    from drive_rig.graph import params_document
    from drive_rig.runner import resolve

    sc = scenarios.make("speed_step", duration=0.05)
    doc = params_document(sc, record=False)
    doc["/controller"]["ros__parameters"]["gains"] = '{"omega_c": -1.0}'
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(doc))
    did = procs.free_domain_id()
    try:
        argv = resolve("drive_rig", "container") + [
            f"{name}={spec.package}/{spec.executable}" for name, spec in sc.nodes.items()] + [
            "--ros-args", "--params-file", str(params)]
        out = subprocess.run(argv, env=procs.clean_env(did), capture_output=True, text=True, timeout=HANG_S)
    finally:
        procs.release_domain_id(did)
    assert out.returncode == 2, out.stderr[-800:]
    assert "error: node controller: omega_c: must be > 0" in out.stderr, out.stderr[-800:]
    assert "Traceback" not in out.stderr
