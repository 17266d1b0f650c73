"""Reference measurements for the rig's benchmark command.

Two numbers the rig's own figures are divided by, measured side by side in the same run
(never compared with constants: the machine is noisy):

* :func:`rclpy_pingpong_rate`: raw rclpy lockstep ping-pong between two processes, the
  ceiling for any lockstep graph of ROS nodes on this machine.
* :func:`gem_dc_steps_per_second`: gym-electric-motor's permanently excited DC motor
  environment stepped with a constant action, an established Python drive simulator.

Command line (prints JSON)::

    python -m drive_rig.bench_reference pingpong [--duration S] [--executor events|single|both] [--msg M]
    python -m drive_rig.bench_reference gem [--dt DT] [--n-steps N]
    python -m drive_rig.bench_reference pong --executor E --msg M      # the echo node
    python -m drive_rig.bench_reference ping --executor E --msg M ...  # the timing node

Both ends of the ping-pong are child processes started by :func:`rclpy_pingpong_rate`
(see its docstring for why); rclpy is imported only inside them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from drive_rig import procs

PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"
QOS_DEPTH = 10
EXECUTORS = ("events", "single")
MSG_TYPES = ("Vector3Stamped", "Float64MultiArray")
GEM_ENV_ID = "Cont-SC-PermExDc-v0"

# a ping not answered within this long is sent again (the first ones can be lost while
# the far end's writer has not yet matched our reader); counted as retransmits
_RESEND_AFTER_S = 0.5


# --------------------------------------------------------------------------------------
# ROS side (runs in the child processes)
# --------------------------------------------------------------------------------------


def _msg_codec(msg: str):
    """(message class, make(), set_seq(m, k), get_seq(m)) for a message type name."""
    if msg == "Vector3Stamped":
        from geometry_msgs.msg import Vector3Stamped

        def make():
            m = Vector3Stamped()
            m.header.frame_id = "bench"
            return m

        def set_seq(m, k):
            m.vector.x = float(k)

        def get_seq(m):
            return int(m.vector.x)

        return Vector3Stamped, make, set_seq, get_seq
    if msg == "Float64MultiArray":
        from std_msgs.msg import Float64MultiArray

        def make():
            m = Float64MultiArray()
            m.data = [0.0] * 8
            return m

        def set_seq(m, k):
            m.data[0] = float(k)

        def get_seq(m):
            return int(m.data[0])

        return Float64MultiArray, make, set_seq, get_seq
    raise ValueError(f"msg must be one of {MSG_TYPES}, got {msg!r}")


def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def _make_executor(name: str, context):
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if name == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be one of {EXECUTORS}, got {name!r}")


def spin_until_shutdown(ex, context, chunk_s: float = 1.0) -> None:
    """Spin ``ex`` until ``context`` is shut down (e.g. by rclpy's SIGINT handler).

    Not ``ex.spin()``: with the EventsExecutor of these wheels (ros-jazzy-rclpy 7.1.6,
    rclpy 7.1.5), ``spin()`` and
    ``spin_until_future_complete(f)`` without a timeout busy-loop at 100 % CPU and run
    no callback at all (measured; any finite timeout works). So: spin in finite chunks
    on a future that never completes.
    """
    from rclpy.executors import Executor  # EventsExecutor is a pybind11 class, not one

    if isinstance(ex, Executor):  # the Python executors: spin() is fine and cheapest
        ex.spin()
        return
    from rclpy.task import Future

    never = Future()
    while context.ok():
        ex.spin_until_future_complete(never, timeout_sec=chunk_s)


def run_pong(executor: str = "events", msg: str = "Vector3Stamped") -> int:
    """The echo node: every message on /bench/ping is published unchanged on /bench/pong.

    Runs until SIGINT/SIGTERM (rclpy's signal handlers shut the context down).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    msg_type, _, _, _ = _msg_codec(msg)
    # the default context: rclpy installs its SIGINT/SIGTERM handlers only for that one
    rclpy.init()
    context = rclpy.get_default_context()
    node = None
    try:
        node = rclpy.create_node("bench_pong", context=context)
        qos = _qos()
        pub = node.create_publisher(msg_type, PONG_TOPIC, qos)
        node.create_subscription(msg_type, PING_TOPIC, pub.publish, qos)
        ex = _make_executor(executor, context)
        ex.add_node(node)
        try:
            spin_until_shutdown(ex, context)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


def run_ping(
    executor: str = "events",
    msg: str = "Vector3Stamped",
    duration_s: float = 3.0,
    warmup_s: float = 0.3,
    match_timeout_s: float = 30.0,
) -> dict:
    """The timing node: lockstep ping-pong against :func:`run_pong`; returns the result dict.

    Waits until both topics are matched (our ping writer has a reader, our pong reader
    has a writer), sends ping k+1 only when pong k has arrived, warms up for
    ``warmup_s``, then counts round trips over ``duration_s``. Timestamps are taken in
    the pong callback, so the rate is completed round trips over the time they took.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.task import Future

    msg_type, make, set_seq, get_seq = _msg_codec(msg)
    rclpy.init()
    context = rclpy.get_default_context()
    node = None
    try:
        node = rclpy.create_node("bench_ping", context=context)
        qos = _qos()
        pub = node.create_publisher(msg_type, PING_TOPIC, qos)
        ping = make()
        done = Future()
        st = {
            "seq": 0,
            "n": 0,
            "phase": "warmup",
            "t_sent": 0.0,
            "retransmits": 0,
            "retransmits_measured": 0,
        }
        clock = time.perf_counter

        def send():
            set_seq(ping, st["seq"])
            st["t_sent"] = clock()
            pub.publish(ping)

        def on_pong(m):
            if st["phase"] == "done" or get_seq(m) != st["seq"]:
                return  # duplicate of a retransmitted ping
            now = clock()
            st["n"] += 1
            st["seq"] += 1
            if st["phase"] == "warmup":
                if now >= st["warm_end"]:
                    st["phase"] = "measure"
                    st["n0"], st["t0"] = st["n"], now
                    st["end"] = now + duration_s
            elif now >= st["end"]:
                st["phase"] = "done"
                st["n1"], st["t1"] = st["n"], now
                done.set_result(True)
                return
            send()

        def on_timer():
            if st["phase"] != "done" and clock() - st["t_sent"] > _RESEND_AFTER_S:
                st["retransmits"] += 1
                if st["phase"] == "measure":
                    st["retransmits_measured"] += 1
                send()

        sub = node.create_subscription(msg_type, PONG_TOPIC, on_pong, qos)

        t_match0 = time.monotonic()
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            if time.monotonic() - t_match0 > match_timeout_s:
                raise TimeoutError(
                    f"no match within {match_timeout_s} s: {PING_TOPIC} readers="
                    f"{pub.get_subscription_count()}, {PONG_TOPIC} writers="
                    f"{sub.get_publisher_count()}"
                )
            time.sleep(0.01)
        match_s = time.monotonic() - t_match0

        node.create_timer(0.1, on_timer)
        ex = _make_executor(executor, context)
        ex.add_node(node)
        # reasonable bound: a lost-then-resent first ping, warm-up, measurement, slack
        budget = warmup_s + duration_s + 30.0
        st["warm_end"] = clock() + warmup_s
        send()
        try:
            ex.spin_until_future_complete(done, timeout_sec=budget)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        if not done.done():
            raise TimeoutError(
                f"ping-pong did not finish within {budget} s (phase {st['phase']}, "
                f"{st['n']} round trips, {st['retransmits']} retransmits)"
            )
        n = st["n1"] - st["n0"]
        elapsed = st["t1"] - st["t0"]
        rate = n / elapsed if elapsed > 0 else float("nan")
        return {
            "round_trips_per_s": rate,
            "one_way_hops_per_s": 2.0 * rate,
            "executor": executor,
            "msg": msg,
            "round_trips": n,
            "measured_s": elapsed,
            "warmup_s": warmup_s,
            "match_s": match_s,
            "retransmits": st["retransmits"],
            "retransmits_measured": st["retransmits_measured"],
            "qos": f"reliable, keep_last {QOS_DEPTH}, volatile",
        }
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


# --------------------------------------------------------------------------------------
# Caller side
# --------------------------------------------------------------------------------------


def rclpy_pingpong_rate(
    duration_s: float = 3.0,
    executor: str = "events",
    msg: str = "Vector3Stamped",
    warmup_s: float = 0.3,
    match_timeout_s: float = 30.0,
    log_dir: str | os.PathLike | None = None,
) -> dict:
    """Raw rclpy lockstep ping-pong round-trip rate between two processes.

    A ponger process echoes every ``msg`` on /bench/ping to /bench/pong; a pinger
    process sends the next ping only after the pong of the previous one (reliable,
    keep-last 10). Both ends use the same executor: ``"events"``
    (``rclpy.experimental.EventsExecutor``) or ``"single"``
    (``rclpy.executors.SingleThreadedExecutor``). The pinger waits for both topics to
    match, warms up ``warmup_s`` and counts round trips over ``duration_s``.

    The pinger is a child process too, not this process: both ends are then fresh
    venv Pythons with nothing else loaded, the same kind of process as the rig's node
    processes whose rate this one is compared with, and the figure does not depend on
    the caller (pytest with its plugins, the rig command with its own rclpy context or
    threads holding the GIL). It also keeps rclpy's global state out of the caller and
    lets a hung run be stopped by killing a process. Cost: one more interpreter start
    (about 0.3 s), which is outside the measured interval.

    Both children get a leased ``ROS_DOMAIN_ID`` (:func:`procs.free_domain_id`) and
    localhost-only discovery. Logs go to ``log_dir`` (kept) or a temporary directory
    (removed on success, its log tails quoted in the error on failure).

    Returns ``{"round_trips_per_s", "one_way_hops_per_s", "executor", ...}`` with
    extra diagnostics (round_trips, measured_s, match_s, retransmits, domain_id,
    pong_stop). Raises RuntimeError if the run fails.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if msg not in MSG_TYPES:
        raise ValueError(f"msg must be one of {MSG_TYPES}, got {msg!r}")
    if not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    keep_logs = log_dir is not None
    logs = Path(log_dir) if keep_logs else Path(tempfile.mkdtemp(prefix="drive_rig_pingpong_"))
    logs.mkdir(parents=True, exist_ok=True)
    result_path = logs / f"ping_{executor}.json"
    result_path.unlink(missing_ok=True)
    domain_id = procs.free_domain_id()
    pong = ping = None
    ok = False
    try:
        env = procs.clean_env(domain_id)
        mod = ["python", "-m", "drive_rig.bench_reference"]
        common = ["--executor", executor, "--msg", msg]
        pong = procs.start_process(mod + ["pong"] + common, env, logs / f"pong_{executor}.log")
        ping = procs.start_process(
            mod + ["ping"] + common + [
                "--duration", repr(float(duration_s)),
                "--warmup", repr(float(warmup_s)),
                "--match-timeout", repr(float(match_timeout_s)),
                "--result", str(result_path),
            ],
            env,
            logs / f"ping_{executor}.log",
        )
        budget = match_timeout_s + warmup_s + duration_s + 45.0
        try:
            ping.wait(timeout=budget)
        except subprocess.TimeoutExpired:
            raise RuntimeError(
                f"pinger did not finish within {budget:.0f} s (logs in {logs})\n"
                f"--- ping log ---\n{procs.read_log_tail(ping)}\n"
                f"--- pong log ---\n{procs.read_log_tail(pong)}"
            ) from None
        pong_stop = procs.stop_process(pong, timeout=5.0)
        if ping.returncode != 0 or not result_path.exists():
            raise RuntimeError(
                f"pinger failed (exit {ping.returncode}; logs in {logs})\n"
                f"--- ping log ---\n{procs.read_log_tail(ping)}\n"
                f"--- pong log ---\n{procs.read_log_tail(pong)}"
            )
        result = json.loads(result_path.read_text())
        result["domain_id"] = domain_id
        result["pong_stop"] = pong_stop
        if keep_logs:
            result["log_dir"] = str(logs)
        ok = True
        return result
    finally:
        for p in (ping, pong):
            if p is not None and p.poll() is None:
                procs.stop_process(p, timeout=3.0)
        procs.release_domain_id(domain_id)
        if not keep_logs and ok:
            shutil.rmtree(logs, ignore_errors=True)


def gem_dc_steps_per_second(
    dt: float = 1e-4,
    n_steps: int = 20000,
    env_id: str = GEM_ENV_ID,
    action: float = 0.02,
    warmup_steps: int = 100,
    seed: int = 0,
) -> dict:
    """Steps per wall second of gym-electric-motor's permanently excited DC motor env.

    ``gem.make(env_id, tau=dt, visualization=())``: continuous-control speed-control
    env with its defaults (ideal 60 V supply, continuous four-quadrant converter,
    default DcPermanentlyExcitedMotor, polynomial static load, ScipyOdeSolver, Wiener
    process reference, current limit constraint); ``visualization=()`` makes GEM's
    initialiser return no MotorDashboard, so nothing records or plots. The env is reset
    with ``seed`` and stepped with the constant normalised voltage ``action`` for
    ``warmup_steps`` (not timed: the env checker's first-step checks, lazy imports),
    reset again, then ``n_steps`` timed steps; a terminated/truncated episode is reset
    (counted in ``resets``; the default action 0.02 = 1.2 V keeps the start-up current
    well under the 210 A limit of GEM's default motor, so none happen).

    Returns ``{"steps_per_s", "sim_seconds_per_wall_second", "env_id", ...}``.
    Raises RuntimeError if gym-electric-motor is not installed.
    """
    try:
        import numpy as np
        import gym_electric_motor as gem
    except ImportError as e:
        raise RuntimeError(
            "gym-electric-motor is not importable in this Python "
            f"({sys.executable}): {e}. It is the benchmark's reference simulator; install "
            "the project's pinned set (tools/setup_venv.sh, requirements.txt has "
            "gym-electric-motor==3.0.3)."
        ) from e
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number, got {dt}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")

    env = gem.make(env_id, tau=dt, visualization=())
    try:
        core = env.unwrapped
        if getattr(core, "visualizations", []):
            raise RuntimeError(f"{env_id}: visualisation still active: {core.visualizations}")
        if not math.isclose(core.physical_system.tau, dt):
            raise RuntimeError(f"{env_id}: tau {core.physical_system.tau} != dt {dt}")
        a = np.full(env.action_space.shape, action, dtype=env.action_space.dtype)

        env.reset(seed=seed)
        for _ in range(warmup_steps):
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        env.reset(seed=seed)

        resets = 0
        step = env.step
        t0 = time.perf_counter()
        for _ in range(n_steps):
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                env.reset()
                resets += 1
        elapsed = time.perf_counter() - t0
    finally:
        env.close()
    rate = n_steps / elapsed
    return {
        "steps_per_s": rate,
        "sim_seconds_per_wall_second": rate * dt,
        "env_id": env_id,
        "dt": dt,
        "n_steps": n_steps,
        "wall_s": elapsed,
        "resets": resets,
        "action": action,
        "ode_solver": type(core.physical_system._ode_solver).__name__
        if hasattr(core.physical_system, "_ode_solver") else None,
        "gem_version": getattr(gem, "__version__", None) or _dist_version("gym-electric-motor"),
    }


def _dist_version(name: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # noqa: BLE001 - informative only
        return None


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m drive_rig.bench_reference",
        description="Reference measurements for the rig's benchmark (JSON on stdout).",
    )
    sub = ap.add_subparsers(dest="cmd", required=True)

    pp = sub.add_parser("pingpong", help="rclpy ping-pong round trips/s between two processes")
    pp.add_argument("--duration", type=float, default=3.0, help="measured seconds [3]")
    pp.add_argument("--warmup", type=float, default=0.3, help="warm-up seconds [0.3]")
    pp.add_argument("--executor", choices=EXECUTORS + ("both",), default="both")
    pp.add_argument("--msg", choices=MSG_TYPES, default="Vector3Stamped")
    pp.add_argument("--repeat", type=int, default=1, help="runs per executor [1]")
    pp.add_argument("--log-dir", default=None, help="keep the node logs here")

    gp = sub.add_parser("gem", help="gym-electric-motor DC motor env steps/s")
    gp.add_argument("--dt", type=float, default=1e-4)
    gp.add_argument("--n-steps", type=int, default=20000)
    gp.add_argument("--env-id", default=GEM_ENV_ID)
    gp.add_argument("--action", type=float, default=0.02)
    gp.add_argument("--repeat", type=int, default=1)

    for name in ("pong", "ping"):
        p = sub.add_parser(name, help=f"the {name} node (started by pingpong)")
        p.add_argument("--executor", choices=EXECUTORS, default="events")
        p.add_argument("--msg", choices=MSG_TYPES, default="Vector3Stamped")
        if name == "ping":
            p.add_argument("--duration", type=float, default=3.0)
            p.add_argument("--warmup", type=float, default=0.3)
            p.add_argument("--match-timeout", type=float, default=30.0)
            p.add_argument("--result", default=None, help="write the JSON result here")

    args = ap.parse_args(argv)
    if args.cmd == "pong":
        return run_pong(args.executor, args.msg)
    if args.cmd == "ping":
        res = run_ping(args.executor, args.msg, args.duration, args.warmup, args.match_timeout)
        text = json.dumps(res)
        if args.result:
            tmp = Path(args.result + ".tmp")
            tmp.write_text(text)
            os.replace(tmp, args.result)
        print(text)
        return 0
    if args.cmd == "pingpong":
        executors = EXECUTORS if args.executor == "both" else (args.executor,)
        for _ in range(max(1, args.repeat)):
            for ex in executors:
                log_dir = None if args.log_dir is None else Path(args.log_dir) / ex
                res = rclpy_pingpong_rate(args.duration, ex, args.msg, args.warmup, log_dir=log_dir)
                print(json.dumps(res), flush=True)
        return 0
    if args.cmd == "gem":
        for _ in range(max(1, args.repeat)):
            res = gem_dc_steps_per_second(args.dt, args.n_steps, args.env_id, args.action)
            print(json.dumps(res), flush=True)
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
