"""drive_rig.bagio: flat values <-> CDR, bag writing/reading/salvage, CSV recordings."""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from drive_core import topics
from drive_core.errors import BagError, InputError, ParameterError
from drive_core.machines import MACHINE_DIR
from drive_rig import bagio
from tests.rigcli import HANG_S

ROOT = Path(__file__).resolve().parents[2]

DESCRIPTION = {
    "machine": yaml.safe_load((MACHINE_DIR / "festo_emms_as_70.yaml").read_text()),
    "controller": {"Kp": 0.05, "Ki": 2.0, "Kd": 0.0, "Tf": 0.0},
    "scenario": {"name": "speed_step", "omega_ref": 200.0, "t_step": 0.01},
    "seed": 42,
    "version": "0.1.0",
}

STATUS = [{"level": 0, "name": "supervisor", "message": "OK", "hardware_id": "rig",
           "values": {"meter": "0.12", "state": "run"}},
          {"level": 2, "name": "watchdog", "message": "controller silent", "hardware_id": "",
           "values": {}}]


def sample_values(key: str, k: int) -> dict:
    """Flat values of sample ``k`` for topic ``key`` (every key but the description)."""
    a = 0.5 + k * 0.125
    msg_type = topics.topic(key).msg_type
    if msg_type == bagio.VECTOR3_STAMPED:
        return {"x": a, "y": -a / 3.0, "z": 1e-3 * k}
    if msg_type == bagio.JOINT_STATE:
        if key == "speed_reference":
            return {"velocity": 10.0 * a}
        # odd samples carry a torque sensor value, even ones an empty effort array
        return {"position": 0.01 * k, "velocity": a, "effort": (0.2 * a if k % 2 else None)}
    if msg_type == bagio.WRENCH_STAMPED:
        return {"torque_z": 0.1 * a, "force_z": -a}
    if msg_type == bagio.TEMPERATURE:
        return {"temperature": 20.0 + a, "variance": 0.01}
    if msg_type == bagio.CLOCK:
        return {}
    if msg_type == bagio.DIAGNOSTIC_ARRAY:
        return {"status": STATUS[: 1 + k % 2]}
    raise AssertionError(key)


def expected_values(key: str, k: int) -> dict:
    """What deserialize gives back for sample_values(key, k)."""
    v = dict(sample_values(key, k))
    msg_type = topics.topic(key).msg_type
    if msg_type == bagio.JOINT_STATE:
        return {f: v.get(f) for f in ("position", "velocity", "effort")}
    if msg_type == bagio.VECTOR3_STAMPED:
        return {f: v.get(f, 0.0) for f in "xyz"}
    if msg_type == bagio.DIAGNOSTIC_ARRAY:
        return {"status": [dict(s, hardware_id=s.get("hardware_id", "")) for s in v["status"]]}
    return v


DATA_KEYS = [k for k in topics.TOPICS if k != "description"]
N_SAMPLES = 40
DT_NS = 100_000  # 10 kHz


def write_full_bag(path: Path, namespace: str = "/rig", n: int = N_SAMPLES) -> bagio.BagWriter:
    with bagio.BagWriter(path, DESCRIPTION, namespace=namespace) as w:
        for k in range(n):
            for key in DATA_KEYS:
                w.write(key, k * DT_NS, sample_values(key, k))
    return w


@pytest.fixture(scope="module")
def full_bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bags") / "full"
    write_full_bag(path)
    return path


# -- flat values <-> CDR -------------------------------------------------------------------

@pytest.mark.parametrize("key", DATA_KEYS)
def test_serialize_round_trip_every_type(key):
    for k in range(4):
        t_ns = 1_234_567_890_123 + k * DT_NS
        raw = bagio.serialize(key, t_ns, sample_values(key, k))
        t_back, values = bagio.deserialize(topics.topic(key).msg_type, raw)
        assert t_back == t_ns
        assert values == expected_values(key, k)


def test_string_round_trip_has_no_stamp():
    raw = bagio.serialize("description", 5, {"data": "machine: dc\n"})
    assert bagio.deserialize(bagio.STRING, raw) == (None, {"data": "machine: dc\n"})


@pytest.mark.parametrize("msg_type", [bagio.VECTOR3_STAMPED, bagio.JOINT_STATE,
                                      bagio.WRENCH_STAMPED, bagio.TEMPERATURE, bagio.CLOCK])
@pytest.mark.parametrize("frame_id", ["", "a", "motor", "shaft_link_12"])
def test_fast_serializer_is_byte_exact_with_rosbags(msg_type, frame_id):
    """The template encoder equals rosbags' own serialisation byte for byte."""
    fast = bagio.serializer(msg_type)
    ref = bagio._rosbags_serializer(msg_type)
    rng = np.random.default_rng(7)
    keys = bagio.FIELDS[msg_type]
    for i in range(30):
        t_ns = int(rng.integers(0, 2**40))
        if msg_type == bagio.JOINT_STATE:
            values = {k: (float(rng.normal()) if (i >> j) & 1 else None) for j, k in enumerate(keys)}
        else:
            values = {k: float(rng.normal()) * 10 for k in keys}
        assert fast(t_ns, values, frame_id) == ref(t_ns, values, frame_id)


def test_joint_state_empty_effort_bytes_are_what_rosbags_reads():
    raw = bagio.serialize("shaft", 7, {"position": 1.0, "velocity": 2.0})
    msg = bagio.typestore().deserialize_cdr(raw, bagio.JOINT_STATE)
    assert list(msg.name) == ["motor_shaft"]
    assert msg.position.tolist() == [1.0] and msg.velocity.tolist() == [2.0]
    assert msg.effort.tolist() == []


def test_joint_state_longer_arrays_fall_back_to_rosbags():
    raw = bagio.serialize("shaft", 7, {"position": [1.0, 2.0], "velocity": 3.0})
    msg = bagio.typestore().deserialize_cdr(raw, bagio.JOINT_STATE)
    assert msg.position.tolist() == [1.0, 2.0]
    assert bagio.deserialize(bagio.JOINT_STATE, raw)[1]["position"] == 1.0


def test_serialize_errors_name_the_problem():
    with pytest.raises(InputError, match="unknown flat value.*'vx'"):
        bagio.serialize("phase_currents", 0, {"vx": 1.0})
    with pytest.raises(InputError, match="temperature"):
        bagio.serialize("temperature_stator", 0, {"variance": 1.0})
    with pytest.raises(InputError, match="cannot serialise"):
        bagio.serialize("phase_currents", 0, {"x": "high"})
    with pytest.raises(KeyError, match="unknown topic key"):
        bagio.serialize("no_such_topic", 0, {})
    with pytest.raises(BagError, match="cannot decode"):
        bagio.deserialize(bagio.VECTOR3_STAMPED, b"\x00\x01\x00\x00\x01")


def test_serialize_rate(capsys):
    """Not a limit, a measurement: the lead wants the number."""
    n = 100_000
    rates = {}
    for key, values in [("phase_currents", {"x": 1.0, "y": 0.0, "z": 0.0}),
                        ("shaft", {"position": 1.0, "velocity": 2.0}),
                        ("load_torque_command", {"torque_z": 0.5}),
                        ("clock", {})]:
        t0 = time.perf_counter()
        for k in range(n):
            bagio.serialize(key, k * DT_NS, values)
        rates[key] = n / (time.perf_counter() - t0)
    ref = bagio._rosbags_serializer(bagio.VECTOR3_STAMPED)
    t0 = time.perf_counter()
    for k in range(n // 4):
        ref(k * DT_NS, {"x": 1.0}, "")
    rates["(rosbags codegen, Vector3Stamped)"] = (n // 4) / (time.perf_counter() - t0)
    with capsys.disabled():
        print("\nserialize rate [msg/s]: " + ", ".join(f"{k} {v:,.0f}" for k, v in rates.items()))
    assert min(rates.values()) > 1000


# -- writing and reading -------------------------------------------------------------------

def test_bag_round_trip_every_topic(full_bag):
    rec = bagio.read_bag(full_bag)
    assert rec.namespace == "/rig"
    for key in DATA_KEYS:
        name = topics.topic_name(key)
        assert rec.topics[name] == N_SAMPLES
        assert rec.types[name] == topics.topic(key).msg_type
        data = rec.topic(key)
        assert data is rec.topic(name)
        assert data.key == key
        np.testing.assert_array_equal(data.t_ns, np.arange(N_SAMPLES) * DT_NS)
        np.testing.assert_array_equal(data.log_t_ns, data.t_ns)  # log time == stamp
        np.testing.assert_allclose(data.t, np.arange(N_SAMPLES) * DT_NS / 1e9)
        for k in range(N_SAMPLES):
            for field, want in expected_values(key, k).items():
                got = data.fields[field][k]
                if want is None:
                    assert math.isnan(got), (key, field, k)
                elif field == "status":
                    assert got == want
                else:
                    assert got == want, (key, field, k)
    assert rec.duration == pytest.approx((N_SAMPLES - 1) * DT_NS / 1e9)
    shaft = rec.topic("shaft")
    assert np.isnan(shaft.effort[0]) and shaft.effort[1] == pytest.approx(0.2 * 0.625)
    assert rec.topic("phase_currents").x[3] == 0.5 + 3 * 0.125


def test_counts_and_description(full_bag, tmp_path):
    w = write_full_bag(tmp_path / "b2", n=5)
    assert w.counts[topics.topic_name("description")] == 1
    assert all(w.counts[topics.topic_name(k)] == 5 for k in DATA_KEYS)
    rec = bagio.read_bag(full_bag)
    assert rec.description == DESCRIPTION
    assert rec.topics[topics.topic_name("description")] == 1
    desc_topic = rec.topic("description")
    assert desc_topic.t_ns.tolist() == [0]
    assert yaml.safe_load(desc_topic.data[0]) == DESCRIPTION
    # also in metadata.yaml custom_data
    meta = yaml.safe_load((full_bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert yaml.safe_load(meta["custom_data"][bagio.DESCRIPTION_KEY]) == DESCRIPTION
    assert meta["custom_data"][bagio.NAMESPACE_KEY] == "/rig"
    assert meta["storage_identifier"] == "mcap"
    assert rec.custom_data[bagio.DESCRIPTION_KEY] == meta["custom_data"][bagio.DESCRIPTION_KEY]
    assert rec.machine.parameters.Kt == pytest.approx(0.797841)


def test_description_from_custom_data_when_topic_not_loaded(full_bag):
    rec = bagio.read_bag(full_bag, topics=["shaft"])
    assert rec.description == DESCRIPTION
    assert rec.has("shaft") and not rec.has("phase_currents")
    assert topics.topic_name("phase_currents") in rec.topics  # listed, not loaded
    with pytest.raises(BagError, match="not loaded"):
        rec.topic("phase_currents")
    nothing = bagio.read_bag(full_bag, topics=[])
    assert not any(nothing.has(k) for k in DATA_KEYS)
    assert nothing.description == DESCRIPTION and len(nothing.topics) == len(topics.TOPICS)


def test_independent_reader_mcap_ros2(full_bag):
    """The `mcap` + `mcap_ros2` reader decodes the same messages, JointState effort empty."""
    from mcap_ros2.reader import read_ros2_messages

    mcap_file = next(full_bag.glob("*.mcap"))
    seen: dict[str, int] = {}
    for m in read_ros2_messages(str(mcap_file)):
        topic_name = m.channel.topic
        k = seen.get(topic_name, 0)
        seen[topic_name] = k + 1
        msg = m.ros_msg
        if topic_name == topics.topic_name("description"):
            assert m.log_time_ns == 0 and yaml.safe_load(msg.data) == DESCRIPTION
            continue
        key = next(key for key in DATA_KEYS if topics.topic_name(key) == topic_name)
        stamp = msg.clock if key == "clock" else msg.header.stamp
        assert stamp.sec * 1_000_000_000 + stamp.nanosec == k * DT_NS == m.log_time_ns
        want = expected_values(key, k)
        mtype = topics.topic(key).msg_type
        if mtype == bagio.JOINT_STATE:
            assert list(msg.name) == [topics.SHAFT_JOINT_NAME]
            for f in ("position", "velocity", "effort"):
                assert list(getattr(msg, f)) == ([] if want[f] is None else [want[f]]), (key, f, k)
        elif mtype == bagio.VECTOR3_STAMPED:
            assert (msg.vector.x, msg.vector.y, msg.vector.z) == (want["x"], want["y"], want["z"])
        elif mtype == bagio.WRENCH_STAMPED:
            assert (msg.wrench.torque.z, msg.wrench.force.z) == (want["torque_z"], want["force_z"])
            assert msg.wrench.torque.x == msg.wrench.force.x == 0.0
        elif mtype == bagio.TEMPERATURE:
            assert (msg.temperature, msg.variance) == (want["temperature"], want["variance"])
        elif mtype == bagio.DIAGNOSTIC_ARRAY:
            got = [{"level": int(s.level), "name": s.name, "message": s.message,
                    "hardware_id": s.hardware_id, "values": {kv.key: kv.value for kv in s.values}}
                   for s in msg.status]
            assert got == want["status"]
    assert all(seen[topics.topic_name(k)] == N_SAMPLES for k in DATA_KEYS)


def test_write_raw_and_other_namespace(tmp_path):
    path = tmp_path / "ns"
    with bagio.BagWriter(path, {"seed": 1}, namespace="/bench2") as w:
        raw = bagio.serialize("shaft", 5, {"position": 1.0, "velocity": 2.0})
        w.write_raw("/bench2/plant/shaft", bagio.JOINT_STATE, 5, raw)
        w.write("phase_currents", 5, {"x": 3.0})
        with pytest.raises(BagError, match="has type"):
            w.write_raw("/bench2/plant/shaft", bagio.VECTOR3_STAMPED, 6, raw)
        with pytest.raises(BagError, match="negative"):
            w.write("phase_currents", -1, {"x": 3.0})
    rec = bagio.read_bag(path)
    assert rec.namespace == "/bench2"
    assert rec.topic("shaft").velocity.tolist() == [2.0]
    assert rec.topic("/bench2/plant/phase_currents").x.tolist() == [3.0]
    assert rec.description == {"seed": 1}


def test_writer_refuses_existing_path(tmp_path):
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagError, match=r"exists.*never overwrites") as info:
        bagio.BagWriter(tmp_path / "exists", None)
    assert str(tmp_path / "exists") in str(info.value)


def test_close_is_idempotent_and_closes_on_exception(tmp_path):
    w = bagio.BagWriter(tmp_path / "c", None)
    w.write("phase_currents", 1, {"x": 1.0})
    w.close()
    w.close()
    assert w.closed
    with pytest.raises(BagError, match="closed"):
        w.write("phase_currents", 2, {"x": 1.0})
    with pytest.raises(RuntimeError):
        with bagio.BagWriter(tmp_path / "e", None) as w2:
            w2.write("phase_currents", 1, {"x": 1.0})
            raise RuntimeError("experiment crashed")
    assert bagio.read_bag(tmp_path / "e").topic("phase_currents").x.tolist() == [1.0]


def test_bag_without_description(tmp_path):
    with bagio.BagWriter(tmp_path / "nd", None) as w:
        w.write("clock", 3, {})
    rec = bagio.read_bag(tmp_path / "nd")
    assert rec.description == {} and rec.machine is None
    assert rec.topic("clock").t_ns.tolist() == [3]


def test_description_values_made_yaml_safe(tmp_path):
    from drive_core.machines import load_machine

    spec = load_machine("festo_emms_as_70")
    desc = {"machine": spec, "gains": np.array([1.0, 2.0]), "seed": np.int64(3), "t": (1, 2)}
    with bagio.BagWriter(tmp_path / "d", desc):
        pass
    rec = bagio.read_bag(tmp_path / "d")
    assert rec.description["gains"] == [1.0, 2.0] and rec.description["seed"] == 3
    assert rec.machine == spec
    with pytest.raises(BagError, match="cannot store a object"):
        bagio.BagWriter(tmp_path / "d2", {"x": object()})


# -- read errors -----------------------------------------------------------------------------

def test_read_missing_path(tmp_path):
    with pytest.raises(BagError, match=r"bag .*nope does not exist"):
        bagio.read_bag(tmp_path / "nope")


def test_read_not_a_bag_dir(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a rosbag2 directory: no metadata.yaml"):
        bagio.read_bag(tmp_path / "empty")
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(BagError, match="is a file, not a rosbag2 directory"):
        bagio.read_bag(tmp_path / "file.txt")


def test_read_required_topic_missing(full_bag, tmp_path):
    with bagio.BagWriter(tmp_path / "small", None) as w:
        w.write("phase_currents", 1, {"x": 1.0})
    with pytest.raises(BagError) as info:
        bagio.read_bag(tmp_path / "small", require=["phase_currents", "shaft"])
    msg = str(info.value)
    assert msg.startswith(f"bag {tmp_path / 'small'} lacks required topic /rig/plant/shaft; it has: ")
    assert "/rig/plant/phase_currents" in msg and "\n" not in msg
    rec = bagio.read_bag(full_bag, topics=["clock"], require=["shaft", "/rig/plant/phase_currents"])
    assert rec.has("shaft") and rec.has("clock") and not rec.has("voltage_command")
    with pytest.raises(BagError, match="lacks topic /rig/nothing"):
        rec.topic("/rig/nothing")


def _truncated_copy(src: Path, dst: Path, fraction: float) -> Path:
    shutil.copytree(src, dst)
    mcap_file = next(dst.glob("*.mcap"))
    size = mcap_file.stat().st_size
    with mcap_file.open("r+b") as fh:
        fh.truncate(int(size * fraction))
    return dst


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory) -> Path:
    """Several MCAP chunks (rosbags closes a chunk at 1 MiB uncompressed)."""
    path = tmp_path_factory.mktemp("bags") / "long"
    with bagio.BagWriter(path, DESCRIPTION) as w:
        for k in range(30_000):
            w.write("phase_currents", k * DT_NS, {"x": float(k)})
            w.write("shaft", k * DT_NS, {"position": 1e-3 * k, "velocity": float(k)})
    return path


@pytest.mark.parametrize("fraction", [0.9, 0.5, 0.05])
def test_truncated_mcap_is_salvaged_with_a_warning(long_bag, tmp_path, fraction):
    bag = _truncated_copy(long_bag, tmp_path / "t", fraction)
    with pytest.warns(bagio.BagWarning) as record:
        rec = bagio.read_bag(bag)
    msg = str(record[0].message)
    assert "truncated" in msg and "lost: /rig/plant/phase_currents" in msg
    assert "recovered" in msg and "of 60001 messages" in msg
    n = rec.topics[topics.topic_name("phase_currents")]
    assert 0 < n < 30_000
    # what was recovered is an exact prefix of what was written
    x = rec.topic("phase_currents").x
    np.testing.assert_array_equal(x, np.arange(n, dtype=float))
    np.testing.assert_array_equal(rec.topic("phase_currents").t_ns, np.arange(n) * DT_NS)
    assert rec.description == DESCRIPTION
    assert rec.warnings and "truncated" in rec.warnings[-1]


def test_truncated_mcap_without_recover_raises(long_bag, tmp_path):
    bag = _truncated_copy(long_bag, tmp_path / "t", 0.5)
    with pytest.raises(BagError, match="truncated"):
        bagio.read_bag(bag, recover=False)


def test_truncated_to_nothing(long_bag, tmp_path):
    bag = _truncated_copy(long_bag, tmp_path / "t", 0.0)
    with pytest.raises(BagError, match="truncated or corrupt and nothing could be recovered"):
        bagio.read_bag(bag)


def test_truncated_summary_only_loses_nothing(long_bag, tmp_path):
    bag = _truncated_copy(long_bag, tmp_path / "t", 0.9995)
    with pytest.warns(bagio.BagWarning, match="recovered all 60001 messages"):
        rec = bagio.read_bag(bag)
    assert rec.topics[topics.topic_name("shaft")] == 30_000


def _run_child(code: str, *args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_killed_writer_leaves_salvageable_bag(tmp_path):
    """A recorder that dies without close(): no metadata.yaml, no footer; read_bag salvages."""
    code = """
        import os, sys
        from drive_rig import bagio
        w = bagio.BagWriter(sys.argv[1], {"seed": 5})
        for k in range(30000):
            w.write("phase_currents", k * 100000, {"x": float(k)})
        os._exit(9)  # no close, no finalizers
    """
    p = _run_child(code, str(tmp_path / "killed"))
    _, err = p.communicate(timeout=HANG_S)
    assert p.returncode == 9, err
    assert not (tmp_path / "killed" / "metadata.yaml").exists()
    with pytest.warns(bagio.BagWarning, match="not closed.*count unknown"):
        rec = bagio.read_bag(tmp_path / "killed")
    n = rec.topics["/rig/plant/phase_currents"]
    assert 10_000 < n <= 30_000
    np.testing.assert_array_equal(rec.topic("phase_currents").x, np.arange(n, dtype=float))
    assert rec.description == {"seed": 5}
    with pytest.raises(BagError, match="not closed"):
        bagio.read_bag(tmp_path / "killed", recover=False)


def test_unhandled_exception_still_closes_bag(tmp_path):
    code = """
        import sys
        from drive_rig import bagio
        w = bagio.BagWriter(sys.argv[1], None)
        for k in range(1000):
            w.write("phase_currents", k, {"x": float(k)})
        raise RuntimeError("controller diverged")
    """
    p = _run_child(code, str(tmp_path / "exc"))
    _, err = p.communicate(timeout=HANG_S)
    assert p.returncode == 1 and "controller diverged" in err
    with warnings.catch_warnings():
        warnings.simplefilter("error", bagio.BagWarning)
        rec = bagio.read_bag(tmp_path / "exc")
    assert rec.topics["/rig/plant/phase_currents"] == 1000


SIGNAL_CHILD = """
    import signal, sys
    from drive_rig import bagio
    # Python's own SIGINT handler, whatever this child inherited (a suite started in the
    # background of a non-interactive shell passes SIGINT on ignored; see the next test)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    w = bagio.BagWriter(sys.argv[1], {"seed": 1})
    bagio.install_signal_close(w)
    k = 0
    try:
        while k < 10_000_000:
            w.write("phase_currents", k * 1000, {"x": float(k)})
            k += 1
            if k == 3000:
                print("ready", flush=True)
    except KeyboardInterrupt:
        print("interrupted", k, w.closed, flush=True)
        sys.exit(3)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_closes_bag_and_chains(tmp_path, sig):
    p = _run_child(SIGNAL_CHILD, str(tmp_path / "sig"))
    assert p.stdout.readline().strip() == "ready"
    p.send_signal(sig)
    out, err = p.communicate(timeout=HANG_S)
    if sig == signal.SIGINT:
        # the previous handler (Python's default) ran after the close: KeyboardInterrupt
        assert p.returncode == 3, err
        assert out.split()[0] == "interrupted" and out.split()[2] == "True"
    else:
        # default disposition restored and the signal re-raised: the process died of it
        assert p.returncode == -signal.SIGTERM, err
    assert (tmp_path / "sig" / "metadata.yaml").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error", bagio.BagWarning)
        rec = bagio.read_bag(tmp_path / "sig")
    n = rec.topics["/rig/plant/phase_currents"]
    assert n >= 3000
    np.testing.assert_array_equal(rec.topic("phase_currents").x, np.arange(n, dtype=float))


IGNORING_CHILD = """
    import signal, sys
    from drive_rig import bagio
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # as under `cmd &` or nohup
    w = bagio.BagWriter(sys.argv[1], {"seed": 1})
    bagio.install_signal_close(w)
    k = 0
    while True:
        w.write("phase_currents", k * 1000, {"x": float(k)})
        k += 1
        if k == 3000:
            print("ready", flush=True)
        elif k == 6000:
            print("still writing", w.closed, flush=True)
"""


def test_an_ignored_sigint_leaves_the_bag_open_and_sigterm_still_closes_it(tmp_path):
    # an ignored SIGINT used to close the bag and then be ignored: the next write failed
    # with "bag ... is closed" (issue 17's fresh-clone failure)
    p = _run_child(IGNORING_CHILD, str(tmp_path / "ign"))
    assert p.stdout.readline().strip() == "ready"
    p.send_signal(signal.SIGINT)
    assert p.stdout.readline().split() == ["still", "writing", "False"]
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=HANG_S)
    assert p.returncode == -signal.SIGTERM, err
    with warnings.catch_warnings():
        warnings.simplefilter("error", bagio.BagWarning)
        rec = bagio.read_bag(tmp_path / "ign")
    n = rec.topics["/rig/plant/phase_currents"]
    assert n >= 6000
    np.testing.assert_array_equal(rec.topic("phase_currents").x, np.arange(n, dtype=float))


def test_install_signal_close_restores_and_chains_python_handler(tmp_path):
    calls = []
    old = signal.signal(signal.SIGUSR1, lambda s, f: calls.append(s))
    try:
        w = bagio.BagWriter(tmp_path / "u", None)
        restore = bagio.install_signal_close(w, signals=[signal.SIGUSR1])
        os.kill(os.getpid(), signal.SIGUSR1)
        time.sleep(0.01)
        assert w.closed and calls == [signal.SIGUSR1]
        restore()
        os.kill(os.getpid(), signal.SIGUSR1)
        time.sleep(0.01)
        assert calls == [signal.SIGUSR1] * 2
    finally:
        signal.signal(signal.SIGUSR1, old)


def test_read_rate(long_bag, capsys):
    t0 = time.perf_counter()
    rec = bagio.read_bag(long_bag)
    dt = time.perf_counter() - t0
    n = sum(rec.topics.values())
    with capsys.disabled():
        print(f"\nread_bag rate: {n / dt:,.0f} msg/s ({n} messages in {dt:.2f} s)")
    assert n == 60_001


def test_vectorised_decode_matches_rosbags(full_bag):
    """The layout decoder gives what message-by-message rosbags decoding gives."""
    from rosbags.highlevel import AnyReader

    with AnyReader([full_bag]) as reader:
        per: dict[str, list] = {}
        for conn, _t, raw in reader.messages():
            per.setdefault(conn.topic, []).append((conn.msgtype, raw))
        deser = reader.typestore.deserialize_cdr
    for name, items in per.items():
        msg_type = items[0][0]
        raws = [r for _m, r in items]
        fast = bagio._decode_fast(msg_type, raws, deser)
        if msg_type not in bagio._LAYOUT_OPS:
            assert fast is None
            continue
        assert fast is not None, name
        t_ns, cols = fast
        for i, raw in enumerate(raws):
            t_ref, v_ref = bagio._PARSERS[msg_type](deser(raw, msg_type))
            assert t_ns[i] == t_ref
            for f, x in v_ref.items():
                assert (math.isnan(cols[f][i]) if x is None else cols[f][i] == x)


# -- inspect, compare, plot ----------------------------------------------------------------

def test_inspect_bag(full_bag):
    text = bagio.inspect_bag(full_bag)
    assert "machine:   dc festo_emms_as_70" in text
    assert "scenario:  speed_step" in text and "seed: 42" in text
    assert "/rig/plant/shaft" in text and "sensor_msgs/msg/JointState" in text
    line = next(x for x in text.splitlines() if "/rig/plant/shaft" in x)
    assert f"{N_SAMPLES:>9d} msgs" in line and "10000 Hz" in line
    assert "duration:  0.0039 s" in text


def test_inspect_truncated_bag(long_bag, tmp_path):
    bag = _truncated_copy(long_bag, tmp_path / "t", 0.5)
    text = bagio.inspect_bag(bag)
    assert "warning:" in text and "truncated" in text


def test_compare_recordings(full_bag, tmp_path):
    a = bagio.read_bag(full_bag)
    path = tmp_path / "b"
    with bagio.BagWriter(path, DESCRIPTION) as w:
        for k in range(N_SAMPLES):
            v = sample_values("shaft", k)
            v["velocity"] += 1e-9 * k
            w.write("shaft", k * DT_NS, v)
            if k < N_SAMPLES - 1:
                w.write("phase_currents", k * DT_NS, sample_values("phase_currents", k))
    b = bagio.read_bag(path)
    same = bagio.compare_recordings(a, a, {"shaft": ["velocity", "effort"], "phase_currents": "x"})
    assert same.ok and same.max_abs_diff == {"shaft.velocity": 0.0, "shaft.effort": 0.0,
                                             "phase_currents.x": 0.0}
    rep = bagio.compare_recordings(a, b, ["shaft.velocity", ("phase_currents", "x"),
                                          "voltage_command.x"],
                                   tolerance={"shaft.velocity": 1e-6})
    assert not rep.ok
    s = rep["shaft.velocity"]
    assert s.ok and s.max_abs_diff == pytest.approx(1e-9 * (N_SAMPLES - 1), rel=1e-3)
    assert s.t_at_max == pytest.approx((N_SAMPLES - 1) * DT_NS / 1e9)
    pc = rep["phase_currents.x"]
    assert not pc.ok and pc.n_common == N_SAMPLES - 1 and pc.note == "stamps differ"
    assert bagio.compare_recordings(a, b, ["phase_currents.x"], allow_missing=True).ok
    assert not rep["voltage_command.x"].ok and "missing" in rep["voltage_command.x"].note
    assert "shaft.velocity" in str(rep) and "NO" in str(rep)


def test_plot_recording_bag_and_csv(full_bag, tmp_path, sidecar_csv):
    from drive_rig import plots

    out = plots.plot_recording(bagio.read_bag(full_bag), tmp_path / "full.png")
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a recording with only some topics still plots (missing panels skipped)
    out2 = plots.plot_recording(bagio.read_csv(sidecar_csv), tmp_path / "csv.png", title="csv")
    assert out2.stat().st_size > 5_000
    with bagio.BagWriter(tmp_path / "clock_only", None) as w:
        w.write("clock", 1, {})
    with pytest.raises(BagError, match="none of the plotted signals"):
        plots.plot_recording(bagio.read_bag(tmp_path / "clock_only"), tmp_path / "x.png")


# -- CSV -----------------------------------------------------------------------------------

SIDECAR = (MACHINE_DIR / "festo_emms_as_70.yaml").read_text()


def write_csv(dir_: Path, header: str, rows: list[str], sidecar: bool = True, name="rec") -> Path:
    path = dir_ / f"{name}.csv"
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    if sidecar:
        (dir_ / f"{name}.yaml").write_text(SIDECAR)
    return path


@pytest.fixture
def sidecar_csv(tmp_path) -> Path:
    rows = [f"{k * 1e-3:.6f},{0.1 * k:.6f},{12.0 + k:.3f},{0.01 * k:.6f},{2.0 * k:.6f},"
            f"{3.0 * k:.6f},0.25,{k % 3}" for k in range(200)]
    return write_csv(tmp_path, "t,ia,va,theta_m,omega_m,omega_ref,torque_load_cmd,extra", rows)


def test_read_csv(sidecar_csv):
    rec = bagio.read_csv(sidecar_csv)
    assert rec.source == "csv"
    assert rec.machine.machine == "dc" and rec.machine.parameters.R == pytest.approx(6.71)
    assert rec.description["machine"]["machine"] == "dc"
    assert list(rec.columns) == ["t", "ia", "va", "theta_m", "omega_m", "omega_ref",
                                 "torque_load_cmd", "extra"]
    np.testing.assert_allclose(rec.columns["omega_m"], 2.0 * np.arange(200))
    shaft = rec.topic("shaft")
    np.testing.assert_allclose(shaft.velocity, rec.columns["omega_m"])
    np.testing.assert_allclose(shaft.position, rec.columns["theta_m"])
    assert "effort" not in shaft.fields
    with pytest.raises(AttributeError, match="has no field 'effort'"):
        _ = shaft.effort
    np.testing.assert_allclose(rec.topic("phase_currents").x, 0.1 * np.arange(200))
    np.testing.assert_allclose(rec.topic("speed_reference").velocity, 3.0 * np.arange(200))
    assert rec.topic("load_torque_command").torque_z[0] == 0.25
    assert rec.topic("shaft").t_ns[5] == 5_000_000
    assert rec.duration == pytest.approx(0.199)
    t, ia = rec.column("ia")
    np.testing.assert_allclose(ia, 0.1 * np.arange(200))
    assert not rec.has("temperature_stator")
    with pytest.raises(BagError, match="lacks topic /rig/plant/temperature/stator"):
        rec.topic("temperature_stator")
    assert any("extra" in w for w in rec.warnings)


def test_bag_column_matches_csv_naming(full_bag):
    rec = bagio.read_bag(full_bag)
    t, w = rec.column("omega_m")
    np.testing.assert_array_equal(w, rec.topic("shaft").velocity)
    with pytest.raises(BagError, match="no bag topic"):
        rec.column("iq")


def test_read_csv_errors(tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        bagio.read_csv(tmp_path / "none.csv")
    p = write_csv(tmp_path, "time,ia", ["0,1", "1,2"], name="not")
    with pytest.raises(BagError, match="has no 't' column"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia", ["0,1", "0.1,2", "0.1,3"], name="dup")
    with pytest.raises(BagError, match=r"strictly increasing; data row 3 \(line 4\)"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia", ["0,1", "0.2,2", "0.1,3"], name="back")
    with pytest.raises(BagError, match="strictly increasing"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia,omega_m", ["0,1,0", "0.1,nan,1"], name="nan")
    with pytest.raises(BagError, match=r"column ia has NaN at data row 2 \(line 3\)"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia", ["0,1", "0.1,2"], sidecar=False, name="noside")
    with pytest.raises(BagError, match=r"missing sidecar .*noside\.yaml"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia", ["0,1", "0.1,abc"], name="text")
    with pytest.raises(BagError, match=r"line 3, column ia: 'abc' is not a number"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia", ["0,1", "0.1"], name="short")
    with pytest.raises(BagError, match="line 3 has 1 values"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia", [], name="empty")
    with pytest.raises(BagError, match="no data rows"):
        bagio.read_csv(p)
    p = write_csv(tmp_path, "t,ia", ["0,1"], sidecar=False, name="badside")
    (tmp_path / "badside.yaml").write_text("machine: dc\nparameters: {R: -1}\n")
    with pytest.raises(ParameterError, match="parameters.R"):
        bagio.read_csv(p)


# -- helpers the recorder and replay use -------------------------------------------------

def test_read_description(full_bag, tmp_path):
    assert bagio.read_description(full_bag) == DESCRIPTION
    with pytest.raises(BagError, match="does not exist"):
        bagio.read_description(tmp_path / "nope")
    with bagio.BagWriter(tmp_path / "nd", None) as w:
        w.write("clock", 1, {})
    assert bagio.read_description(tmp_path / "nd") == {}


def test_iter_raw(full_bag, long_bag, tmp_path):
    names = [topics.topic_name("shaft"), "clock", "/rig/plant/temperature/nowhere"]
    it = bagio.iter_raw(full_bag, names)
    items = list(it)
    assert {n for n, _t, _r in items} == {"/rig/plant/shaft", "/clock"}
    assert len(items) == 2 * N_SAMPLES
    ts = [t for _n, t, _r in items]
    assert ts == sorted(ts)
    name, t, raw = next(x for x in items if x[0] == "/rig/plant/shaft")
    assert bagio.deserialize(bagio.JOINT_STATE, raw) == (t, expected_values("shaft", 0))
    assert len(list(bagio.iter_raw(full_bag))) == sum(bagio.read_bag(full_bag).topics.values())
    with pytest.raises(BagError, match="does not exist"):  # at the call, not at next()
        bagio.iter_raw(tmp_path / "nope", names)
    bag = _truncated_copy(long_bag, tmp_path / "t", 0.5)
    with pytest.warns(bagio.BagWarning, match="truncated"):
        salvaged = list(bagio.iter_raw(bag, ["phase_currents"]))
    assert 0 < len(salvaged) < 30_000
    assert [bagio.deserialize(bagio.VECTOR3_STAMPED, r)[1]["x"] for _n, _t, r in salvaged] == \
        list(map(float, range(len(salvaged))))


def test_set_custom_data(tmp_path):
    w = bagio.BagWriter(tmp_path / "cd", {"seed": 1})
    w.set_custom_data("rig.recording", "complete: true\n")
    with pytest.raises(BagError, match="must be str"):
        w.set_custom_data("rig.x", 3)
    w.close()
    with pytest.raises(BagError, match="closed"):
        w.set_custom_data("rig.recording", "late")
    rec = bagio.read_bag(tmp_path / "cd")
    assert rec.custom_data["rig.recording"] == "complete: true\n"
    assert rec.description == {"seed": 1}
