"""Process utilities for starting and stopping ROS 2 node processes.

Every ROS node process the rig starts goes through this module, because the ROS wheels
from PyPI impose three rules (see ``shared/design/ros-on-pypi.md``):

* The venv's ``ros_wheels_bootstrapper.pth`` re-executes every venv Python once with
  ``LD_LIBRARY_PATH`` set and ``_ROS_WHEELS_BOOTSTRAP_COMPLETE=1``. A child that inherits
  the guard variable without the right library path fails to import rclpy, so children
  get an environment without both (:func:`clean_env`) and are started with the venv's
  interpreter (:func:`python_executable`), which then bootstraps itself.
* Discovery must stay on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and every
  concurrent run needs its own ``ROS_DOMAIN_ID`` (:func:`free_domain_id`).
* Fast DDS's shared-memory transport leaks ``/dev/shm/fastrtps_*`` files when a process is
  SIGKILLed (:func:`cleanup_fastdds_shm`).

No rclpy import here: the module is usable from any process.
"""

from __future__ import annotations

import errno
import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Mapping, Sequence

__all__ = [
    "DOMAIN_ID_MIN",
    "DOMAIN_ID_MAX",
    "LOCK_DIR",
    "python_executable",
    "clean_env",
    "free_domain_id",
    "release_domain_id",
    "held_domain_ids",
    "start_process",
    "stop_process",
    "cleanup_fastdds_shm",
    "read_log_tail",
]

#: Domain ids handed out by :func:`free_domain_id` (inclusive). 0 is left to the user's
#: own ROS tools; 101 is the highest id whose ports fit below 32768 on Linux.
DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 101

#: Directory of the per-domain lock files (override with DRIVE_RIG_LOCK_DIR).
LOCK_DIR = Path(os.environ.get("DRIVE_RIG_LOCK_DIR", "/tmp/drive_rig_domain_locks"))

# Variables set by the venv's ROS bootstrapper; a child must not inherit them.
_BOOTSTRAP_VARS = ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH")

_leases_lock = threading.Lock()
_leases: dict[int, int] = {}  # domain id -> fd holding the flock


def python_executable() -> str:
    """The interpreter to start child Pythons with: the venv's (``sys.executable``)."""
    return sys.executable


def clean_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a child ROS process.

    A copy of ``os.environ`` without ``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` and
    ``LD_LIBRARY_PATH`` (the child's bootstrapper sets both again), with
    ``ROS_DOMAIN_ID=domain_id``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
    ``PYTHONUNBUFFERED=1``; then ``extra`` on top (values converted with ``str``).
    """
    if not isinstance(domain_id, int) or isinstance(domain_id, bool):
        raise TypeError(f"domain_id must be an int, got {domain_id!r}")
    if not 0 <= domain_id <= 232:
        raise ValueError(f"domain_id {domain_id} out of range 0..232")
    env = {k: v for k, v in os.environ.items() if k not in _BOOTSTRAP_VARS}
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    from drive_ros import with_fastdds_profile   # the rig's reliable-writer heartbeat

    env = with_fastdds_profile(env)
    if extra:
        env.update({str(k): str(v) for k, v in extra.items()})
    return env


def _lock_dir() -> Path:
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    try:  # shared by every user of the machine
        os.chmod(LOCK_DIR, 0o1777)
    except OSError:
        pass
    return LOCK_DIR


def domain_from_env() -> int | None:
    """``ROS_DOMAIN_ID`` of this environment, if set (a user's own graph lives there)."""
    value = os.environ.get("ROS_DOMAIN_ID", "").strip()
    return int(value) if value.isdigit() else None


def free_domain_id() -> int:
    """Lease a ROS domain id in 1..101 that no other caller holds.

    Each id has a lock file ``LOCK_DIR/domain_<id>.lock``; the lease is an exclusive
    ``flock`` on it, held by an open descriptor of this process. flock locks belong to
    the open file, so two callers never get the same id, whether they are other
    processes, threads or two calls in this process. The lock goes away when the
    process exits however it exits (no stale locks), or with :func:`release_domain_id`.

    :func:`start_process` hands the descriptor to children whose environment names a
    leased domain, so the id stays taken until the last process using it has exited,
    even if this process dies first. The search starts at a pid-dependent id so that
    parallel runs rarely contend for the same file.

    Raises RuntimeError when every id is taken.
    """
    d = _lock_dir()
    n = DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1
    start = os.getpid() % n
    for i in range(n):
        did = DOMAIN_ID_MIN + (start + i) % n
        path = d / f"domain_{did}.lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError:
            continue  # e.g. another user's file without write permission
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                continue
            raise
        try:  # informative only
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:
            pass
        with _leases_lock:
            _leases[did] = fd
        return did
    raise RuntimeError(
        f"no free ROS domain id in {DOMAIN_ID_MIN}..{DOMAIN_ID_MAX} (locks in {d})"
    )


def release_domain_id(domain_id: int) -> None:
    """Give a leased id back (no-op for an id this process does not hold).

    Children started with :func:`start_process` on that domain keep it locked until
    they exit.
    """
    with _leases_lock:
        fd = _leases.pop(domain_id, None)
    if fd is not None:
        os.close(fd)


def held_domain_ids() -> list[int]:
    """Ids leased by this process and not released."""
    with _leases_lock:
        return sorted(_leases)


def start_process(
    argv: Sequence[str],
    env: Mapping[str, str],
    log_path: str | os.PathLike,
    cwd: str | os.PathLike | None = None,
) -> subprocess.Popen:
    """Start ``argv`` in its own session and process group, stdout+stderr to ``log_path``.

    ``argv[0] == "python"`` is replaced by :func:`python_executable`. Build ``env`` with
    :func:`clean_env`. The log file is truncated; its parent directory is created. The
    returned Popen has ``log_path`` as an attribute. If ``env['ROS_DOMAIN_ID']`` is a
    domain this process leased, the child inherits the lease (see
    :func:`free_domain_id`).
    """
    argv = [str(a) for a in argv]
    if not argv:
        raise ValueError("empty argv")
    if argv[0] == "python":
        argv[0] = python_executable()
    log_path = Path(log_path)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    pass_fds: tuple[int, ...] = ()
    try:
        did = int(env.get("ROS_DOMAIN_ID", ""))
    except ValueError:
        did = None
    with _leases_lock:
        if did in _leases:
            pass_fds = (_leases[did],)
    with open(log_path, "wb") as log:
        p = subprocess.Popen(
            argv,
            env=dict(env),
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            pass_fds=pass_fds,
            close_fds=True,
            preexec_fn=_default_stop_signals,
        )
    p.log_path = log_path  # type: ignore[attr-defined]
    return p


def _default_stop_signals() -> None:
    """In the child, before exec: SIGINT and SIGTERM back to their default disposition.

    Ignored dispositions survive ``exec``: a runner started in the background of a
    non-interactive shell (``cmd &``, CI harnesses, ``nohup``) ignores SIGINT, and so would
    every child, which :func:`stop_process` stops with SIGINT. The children are ours to stop.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)  # start_process made the child its group leader
    except ProcessLookupError:
        pass
    except PermissionError:
        try:
            p.send_signal(sig)
        except ProcessLookupError:
            pass


def interrupt(p: subprocess.Popen) -> None:
    """Send SIGINT to the process group of ``p`` without waiting (see :func:`stop_process`)."""
    if p.poll() is None:
        _signal_group(p, signal.SIGINT)



# After SIGINT a node handles what it has received, waits (up to 4 s, node.on_shutdown) for its
# samples to be acknowledged and publishes its final counts; the recorder drains (up to its
# drain_timeout) and closes the bag. Escalating to SIGTERM loses those counts, so the grace is
# generous: on a loaded machine the same work takes several times longer. A process that
# exits sooner is not waited for.
NODE_STOP_GRACE_S = 30.0
RECORDER_STOP_GRACE_S = 60.0


def stop_process(p: subprocess.Popen, timeout: float = 5.0) -> str:
    """Stop a process started with :func:`start_process` and its process group.

    Sends SIGINT, waits up to ``timeout`` s; then SIGTERM, waits ``timeout`` s; then
    SIGKILL. Returns what was needed: ``"exited"`` (it had already exited),
    ``"SIGINT"``, ``"SIGTERM"`` or ``"SIGKILL"``. The exit status is in
    ``p.returncode``. Members of the group left behind by the leader get the same
    escalation. After a SIGKILL, :func:`cleanup_fastdds_shm` removes the
    shared-memory files it may have leaked.
    """
    pgid = p.pid
    if p.poll() is not None and not _group_alive(pgid):
        return "exited"
    needed = "exited"
    for sig, name in ((signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM"),
                      (signal.SIGKILL, "SIGKILL")):
        _signal_group(p, sig)
        needed = name
        deadline = time.monotonic() + (timeout if sig != signal.SIGKILL else max(timeout, 5.0))
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            continue
        # leader gone: wait for the rest of its group, if any
        while _group_alive(pgid) and time.monotonic() < deadline:
            time.sleep(0.02)
        if not _group_alive(pgid):
            break
    if p.returncode is None:  # SIGKILLed but not reaped within the wait
        p.wait()
    if needed == "SIGKILL":
        try:
            cleanup_fastdds_shm()
        except OSError:
            pass
    return needed


def _shm_holders(shm_dir: Path) -> tuple[set[str], set[tuple[int, int]]]:
    """Paths under ``shm_dir`` mapped or open by a readable process.

    Returns (set of paths, set of (st_dev, st_ino) of open files).
    """
    prefix = str(shm_dir).rstrip("/") + "/"
    paths: set[str] = set()
    inodes: set[tuple[int, int]] = set()
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        base = f"/proc/{entry.name}"
        try:
            with open(f"{base}/maps", "r", errors="replace") as f:
                for line in f:
                    i = line.find(prefix)
                    if i >= 0:
                        paths.add(line[i:].rstrip("\n").removesuffix(" (deleted)"))
        except OSError:
            pass
        try:
            fds = os.listdir(f"{base}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f"{base}/fd/{fd}")
            except OSError:
                continue
            if target.startswith(prefix):
                paths.add(target.removesuffix(" (deleted)"))
                try:
                    st = os.stat(f"{base}/fd/{fd}")
                    inodes.add((st.st_dev, st.st_ino))
                except OSError:
                    pass
    return paths, inodes


def _shm_family(name: str) -> str:
    """'sem.fastrtps_port7000_mutex', 'fastrtps_port7000_el' -> 'fastrtps_port7000'."""
    name = name.removeprefix("sem.")
    for suffix in ("_mutex", "_el"):
        name = name.removesuffix(suffix)
    return name


def cleanup_fastdds_shm(
    shm_dir: str | os.PathLike = "/dev/shm", min_age_s: float = 2.0, dry_run: bool = False
) -> list[str]:
    """Remove stale Fast DDS shared-memory files; return the removed paths.

    Candidates are ``fastrtps_*`` and ``sem.fastrtps_*`` in ``shm_dir`` owned by this
    user and older than ``min_age_s`` (a file that a starting participant has created
    but not yet mapped is not taken for stale). A candidate is removed only if no
    process has it, or another file of its family (a segment or port with its ``_el``
    lock file and ``sem.*_mutex`` semaphore), mapped (``/proc/*/maps``) or open
    (``/proc/*/fd``). Processes whose ``/proc`` entries this user cannot read belong to
    other users; they are assumed not to hold this user's files (as root, every process
    is read). ``dry_run``: only return what would be removed.
    """
    shm = Path(shm_dir)
    if not shm.is_dir():
        return []
    uid = os.geteuid()
    now = time.time()
    candidates = []
    for entry in os.scandir(shm):
        if not (entry.name.startswith("fastrtps_") or entry.name.startswith("sem.fastrtps_")):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if st.st_uid != uid or now - st.st_mtime < min_age_s:
            continue
        candidates.append((entry.path, st))
    if not candidates:
        return []
    held_paths, held_inodes = _shm_holders(shm)
    # A port's named semaphore (sem.fastrtps_portN_mutex) is opened only while in use,
    # so it shows in no process's maps: judge each family (segment or port, its _el lock
    # file, its semaphore) as a whole, by every file of it in shm_dir.
    held_families = set()
    for entry in os.scandir(shm):
        if not (entry.name.startswith("fastrtps_") or entry.name.startswith("sem.fastrtps_")):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if entry.path in held_paths or (st.st_dev, st.st_ino) in held_inodes:
            held_families.add(_shm_family(entry.name))
        elif st.st_uid != uid or now - st.st_mtime < min_age_s:
            held_families.add(_shm_family(entry.name))  # not ours to judge, or too young
    removed = []
    for path, st in candidates:
        if _shm_family(os.path.basename(path)) in held_families:
            continue
        if dry_run:
            removed.append(path)
            continue
        try:
            os.unlink(path)
        except FileNotFoundError:
            continue
        except OSError:
            continue
        removed.append(path)
    return removed


def read_log_tail(p_or_path: subprocess.Popen | str | os.PathLike, n_chars: int = 4000) -> str:
    """Last ``n_chars`` characters of a process log (for error messages)."""
    path = getattr(p_or_path, "log_path", p_or_path)
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - n_chars))
            return f.read().decode(errors="replace")
    except OSError as e:
        return f"<no log {path}: {e}>"

