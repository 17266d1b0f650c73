"""The committed reference recording bags/reference/load_step (see bags/README.md).

It is read with the rig's bag tools, summarised by ``rig inspect``, and replayed: the
load-torque observer run against it (configured from the bag's own description) must
reproduce the recorded estimate exactly. A copy without the shaft topic is bad input for
that replay.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drive_core.topics import TOPICS
from tests.rigcli import run_rig
from drive_rig.bagio import BagWriter, compare_recordings, iter_raw, read_bag
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / ".venv" / "bin" / "rig"
BAG = ROOT / "bags" / "reference" / "load_step"
DT_NS = 100_000
DURATION = 0.25
N = int(round(DURATION * 1e9 / DT_NS)) + 1            # samples t_0 .. t_N-1, both ends included

# contract topics (shared/design/rig-contract.md) the DC rig publishes; the winding
# temperatures exist "where sensors exist", and the DC plant has none
CONTRACT = ("clock", "phase_currents", "phase_voltages", "voltage_command", "shaft",
            "load_torque_command", "speed_reference")
# one sample per period, stamped k * dt; the scenario's references run one period ahead
LOCKSTEP = ("clock", "phase_currents", "phase_voltages", "voltage_command", "shaft",
            "current_reference", "protection_limits", "load_torque_estimate")
AHEAD = ("speed_reference", "load_torque_command")


_run_rig = run_rig


@pytest.fixture(scope="module")
def rec():
    assert BAG.is_dir(), f"reference bag {BAG} is missing (see bags/README.md)"
    return read_bag(BAG)


def test_reference_bag_holds_the_contract_topics_and_its_description(rec):
    for key in CONTRACT:
        name = TOPICS[key].name(rec.namespace)
        assert name in rec.topics, f"{name} missing from {BAG}"
        assert rec.types[name] == TOPICS[key].msg_type
    for key in ("temperature_stator", "temperature_rotor"):
        assert not rec.has(key)
    d = rec.description
    assert d["scenario"] == "load_step"
    assert d["parameters"]["duration"] == DURATION and d["parameters"]["load"] == 1.5
    assert d["machine"]["name"] == "festo_emms_as_70"
    assert d["machine"]["parameters"]["Kt"] == pytest.approx(0.797841)
    assert d["nodes"]["plant"]["parameters"]["machine"] == "festo_emms_as_70"
    for key in LOCKSTEP:
        t_ns = rec.topic(key).t_ns
        assert np.array_equal(t_ns, np.arange(N) * DT_NS), key
    for key in AHEAD:
        t_ns = rec.topic(key).t_ns
        assert np.array_equal(t_ns, np.arange(N + 1) * DT_NS), key
    # what the bag shows: 1.5 N m at 0.15 s, the observer's estimate settles on it
    est = rec.topic("load_torque_estimate")
    assert np.mean(est.torque_z[est.t > 0.2]) == pytest.approx(1.5, rel=0.02)


def test_rig_inspect_lists_the_topics(tmp_path):
    rc, out = _run_rig(["inspect", str(BAG)], tmp_path / "inspect.log")
    assert rc == 0, out
    assert "Traceback" not in out
    for key in CONTRACT + ("current_reference", "load_torque_estimate", "protection_limits"):
        assert TOPICS[key].name() in out, f"{TOPICS[key].name()} not listed:\n{out}"
    assert "load_step" in out and "festo_emms_as_70" in out


def test_replayed_observer_reproduces_the_recorded_estimate_exactly(rec, tmp_path):
    from drive_rig.replay import replay

    out = tmp_path / "r"
    summary = replay(BAG, run_nodes=["load_torque_observer"], out=out, timeout=HANG_S)
    assert "recorder: complete" in summary, summary
    again = read_bag(out)
    assert again.description.get("replayed_nodes") == ["load_torque_observer"]
    # the new bag holds every republished input, head and tail (the replay waits for all
    # subscribers, observer and recorder, and for their acknowledgements)
    for key in ("clock", "phase_currents", "shaft"):
        assert np.array_equal(again.topic(key).t_ns, rec.topic(key).t_ns), key
    n_est = len(again.topic("load_torque_estimate"))
    assert n_est == N, (f"the replayed observer published {n_est} of {N} estimates (stopped "
                        f"before it had worked through its input queue?)\n{summary}")
    report = compare_recordings(rec, again, [("load_torque_estimate", "torque_z"),
                                             ("load_torque_estimate", "force_z")], tolerance=0.0)
    assert report.ok, str(report)


def _copy_without(src: Path, dst: Path, drop: str) -> None:
    meta = read_bag(src, topics=["description"])
    keep = [n for n in meta.topics if n != drop and n != TOPICS["description"].name(meta.namespace)]
    with BagWriter(dst, description=meta.description, namespace=meta.namespace) as w:
        for name, t_ns, raw in iter_raw(src, keep):
            w.write_raw(name, meta.types[name], t_ns, raw)


def test_replay_of_a_bag_without_the_shaft_topic_names_it(tmp_path):
    copy = tmp_path / "no_shaft"
    _copy_without(BAG, copy, "/rig/plant/shaft")
    assert "/rig/plant/shaft" not in read_bag(copy, topics=["description"]).topics
    rc, out = _run_rig(["replay", str(copy), "--run", "load_torque_observer"], tmp_path / "replay.log")
    lines = [line for line in out.splitlines() if line.strip()]
    assert rc == 2, f"exit code {rc}, expected 2:\n{out}"
    assert "Traceback" not in out
    assert len(lines) == 1 and "/rig/plant/shaft" in lines[0], out
