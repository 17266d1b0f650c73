"""drive_rig.procs (process utilities) and drive_rig.bench_reference (reference figures).

No test asserts a timing: the machine is noisy. Rates are only checked to be positive.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time

import pytest

from drive_rig import bench_reference, procs


@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    """Domain lock files in a private directory, for this process and its children."""
    d = tmp_path / "locks"
    monkeypatch.setattr(procs, "LOCK_DIR", d)
    monkeypatch.setenv("DRIVE_RIG_LOCK_DIR", str(d))
    yield d
    for did in procs.held_domain_ids():
        procs.release_domain_id(did)


def _wait_for_log(path, text, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.02)
    raise AssertionError(f"{text!r} not in {path} after {timeout} s: {procs.read_log_tail(path)}")


# ---------------------------------------------------------------------------- clean_env


def test_clean_env_removes_bootstrap_variables_and_sets_discovery(monkeypatch):
    monkeypatch.setenv("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "1")
    monkeypatch.setenv("LD_LIBRARY_PATH", "/somewhere/ros_rcl.libs")
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")
    monkeypatch.setenv("DRIVE_RIG_TEST_KEEP", "kept")

    env = procs.clean_env(42, extra={"AMENT_PREFIX_PATH": "/opt/x", "N": 3})

    assert "_ROS_WHEELS_BOOTSTRAP_COMPLETE" not in env
    assert "LD_LIBRARY_PATH" not in env
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["PYTHONUNBUFFERED"] == "1"
    assert env["DRIVE_RIG_TEST_KEEP"] == "kept"
    assert env["AMENT_PREFIX_PATH"] == "/opt/x"
    assert env["N"] == "3"
    # a copy: the caller's environment is untouched
    assert os.environ["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] == "1"
    assert os.environ["ROS_DOMAIN_ID"] == "0"


@pytest.mark.parametrize("bad", [-1, 233, "7", 1.0, True])
def test_clean_env_rejects_bad_domain_ids(bad):
    with pytest.raises((TypeError, ValueError)):
        procs.clean_env(bad)


# ------------------------------------------------------------------------ free_domain_id


def test_free_domain_id_distinct_within_one_process(lock_dir):
    a = procs.free_domain_id()
    b = procs.free_domain_id()
    assert a != b
    assert all(procs.DOMAIN_ID_MIN <= x <= procs.DOMAIN_ID_MAX for x in (a, b))
    assert set(procs.held_domain_ids()) >= {a, b}


_LEASE_CHILD = (
    "import sys\n"
    "from drive_rig import procs\n"
    "print(procs.free_domain_id(), flush=True)\n"
    "sys.stdin.readline()\n"
)


def test_free_domain_id_distinct_for_concurrent_processes(lock_dir):
    env = procs.clean_env(0)  # DRIVE_RIG_LOCK_DIR is in os.environ (fixture)
    children = [
        subprocess.Popen([procs.python_executable(), "-c", _LEASE_CHILD], env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    try:
        ids = [int(c.stdout.readline()) for c in children]  # both hold their lease now
        mine = procs.free_domain_id()
        assert len({*ids, mine}) == 3, (ids, mine)
    finally:
        for c in children:
            c.communicate("\n", timeout=30)
    assert all(c.returncode == 0 for c in children)


def test_release_domain_id_frees_the_lock(lock_dir):
    did = procs.free_domain_id()
    path = lock_dir / f"domain_{did}.lock"
    fd = os.open(path, os.O_RDWR)
    try:
        with pytest.raises(BlockingIOError):
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        procs.release_domain_id(did)
        assert did not in procs.held_domain_ids()
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free now
    finally:
        os.close(fd)


def test_children_keep_the_domain_lease(lock_dir, tmp_path):
    did = procs.free_domain_id()
    p = procs.start_process(
        ["python", "-c", "print('ready', flush=True); import time; time.sleep(30)"],
        procs.clean_env(did), tmp_path / "child.log")
    try:
        _wait_for_log(tmp_path / "child.log", "ready")
        procs.release_domain_id(did)  # the child still holds it
        fd = os.open(lock_dir / f"domain_{did}.lock", os.O_RDWR)
        try:
            with pytest.raises(BlockingIOError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        finally:
            os.close(fd)
    finally:
        procs.stop_process(p, timeout=5)


# ------------------------------------------------------------------ start / stop_process

_SLEEPER = "print('ready', flush=True); import time; time.sleep(30)"


def test_start_and_stop_with_sigint(lock_dir, tmp_path):
    log = tmp_path / "logs" / "sleeper.log"
    did = procs.free_domain_id()
    p = procs.start_process(["python", "-c", _SLEEPER], procs.clean_env(did), log)
    try:
        assert os.getpgid(p.pid) == p.pid  # its own process group
        _wait_for_log(log, "ready")  # the child's output goes to the log
        assert p.poll() is None
        assert procs.stop_process(p, timeout=60) == "SIGINT"
        assert p.returncode is not None and p.returncode != 0
        assert "KeyboardInterrupt" in log.read_text()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_sigint_stops_a_child_even_when_this_process_ignores_it(lock_dir, tmp_path):
    # a suite or runner started in the background of a non-interactive shell ignores SIGINT,
    # and an ignored disposition survives exec: the children must get the default back
    log = tmp_path / "logs" / "sleeper.log"
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        p = procs.start_process(["python", "-c", _SLEEPER], procs.clean_env(procs.free_domain_id()),
                                log)
    finally:
        signal.signal(signal.SIGINT, old)
    try:
        _wait_for_log(log, "ready")
        assert procs.stop_process(p, timeout=60) == "SIGINT"
        assert "KeyboardInterrupt" in log.read_text()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_start_process_uses_the_venv_python_and_a_clean_env(lock_dir, tmp_path):
    log = tmp_path / "env.log"
    code = ("import os, sys; print(sys.executable); "
            "print(os.environ['_ROS_WHEELS_BOOTSTRAP_COMPLETE'], os.environ['ROS_DOMAIN_ID'])")
    did = procs.free_domain_id()
    p = procs.start_process(["python", "-c", code], procs.clean_env(did), log)
    p.wait(timeout=30)
    out = log.read_text().split()
    assert p.returncode == 0, out
    # the venv interpreter bootstrapped itself again (the variable is back, set by the child)
    assert out[0] == sys.executable
    assert out[1:] == ["1", str(did)]


@pytest.mark.parametrize(
    "ignore, expected",
    [
        ("SIGINT", "SIGTERM"),
        ("SIGINT SIGTERM", "SIGKILL"),
    ],
)
def test_stop_process_escalates(lock_dir, tmp_path, ignore, expected):
    sigs = "; ".join(f"signal.signal(signal.{s}, signal.SIG_IGN)" for s in ignore.split())
    code = f"import signal, time; {sigs}; print('ready', flush=True); time.sleep(30)"
    log = tmp_path / "stubborn.log"
    p = procs.start_process(["python", "-c", code], procs.clean_env(procs.free_domain_id()), log)
    try:
        _wait_for_log(log, "ready")
        assert procs.stop_process(p, timeout=0.5) == expected
        assert p.returncode is not None
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_stop_process_on_an_exited_process(lock_dir, tmp_path):
    p = procs.start_process(["python", "-c", "pass"], procs.clean_env(procs.free_domain_id()),
                            tmp_path / "quick.log")
    p.wait(timeout=30)
    assert procs.stop_process(p) == "exited"
    assert p.returncode == 0


# ------------------------------------------------------------------- cleanup_fastdds_shm


def _touch(path, age_s=60.0):
    path.write_bytes(b"x")
    t = time.time() - age_s
    os.utime(path, (t, t))
    return path


def test_cleanup_fastdds_shm_removes_only_unheld_families(tmp_path):
    shm = tmp_path / "shm"
    shm.mkdir()
    stale = [_touch(shm / n) for n in (
        "fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el",
        "fastrtps_port7411", "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex")]
    held = [_touch(shm / n) for n in (
        "fastrtps_port7413", "fastrtps_port7413_el", "sem.fastrtps_port7413_mutex")]
    young = _touch(shm / "fastrtps_fedcba9876543210", age_s=0.0)
    other = _touch(shm / "unrelated_file")
    fd = os.open(held[1], os.O_RDONLY)  # this process holds one file of the 7413 family
    try:
        assert sorted(procs.cleanup_fastdds_shm(shm, dry_run=True)) == sorted(map(str, stale))
        assert all(p.exists() for p in stale)  # dry run
        removed = procs.cleanup_fastdds_shm(shm, min_age_s=5.0)
    finally:
        os.close(fd)
    assert sorted(removed) == sorted(map(str, stale))
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in [*held, young, other])


def test_cleanup_fastdds_shm_missing_dir(tmp_path):
    assert procs.cleanup_fastdds_shm(tmp_path / "nope") == []


# ------------------------------------------------------------------ reference measurements


@pytest.mark.integration
@pytest.mark.parametrize("executor", ["events", "single"])
def test_rclpy_pingpong_rate(executor):
    res = bench_reference.rclpy_pingpong_rate(duration_s=0.5, executor=executor)
    assert res["executor"] == executor
    assert res["round_trips_per_s"] > 0
    assert res["one_way_hops_per_s"] == pytest.approx(2 * res["round_trips_per_s"])
    assert res["round_trips"] > 0
    assert res["pong_stop"] == "SIGINT"  # the ponger shuts down cleanly on SIGINT


def test_gem_dc_steps_per_second():
    res = bench_reference.gem_dc_steps_per_second(n_steps=500)
    assert res["steps_per_s"] > 0
    assert res["sim_seconds_per_wall_second"] == pytest.approx(res["steps_per_s"] * 1e-4)
    assert res["env_id"] == bench_reference.GEM_ENV_ID
    assert res["resets"] == 0


def test_gem_missing_gives_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "gym_electric_motor", None)  # import raises ImportError
    with pytest.raises(RuntimeError, match="gym-electric-motor"):
        bench_reference.gem_dc_steps_per_second(n_steps=10)
