"""``rig replay``: republish a bag and run estimator / protection nodes against it.

The nodes are configured from the bag's own description (the parameters they had when
the bag was recorded), so the replay reproduces what they computed live; their outputs,
with the replayed inputs, are recorded into a new bag.
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict
from pathlib import Path

import yaml

from drive_core.errors import BagError, RigError
from drive_core.topics import TOPICS

from . import procs
from .bagio import bag_topics, read_description, resolve_topics
from .replay_node import DEFAULT_KEYS
from .runner import resolve
from .scenarios import EXECUTABLES, STAGES, NodeSpec


#: how long [s] the replay waits for the nodes and the recorder it started to subscribe
MATCH_TIMEOUT = 60.0
#: how long [s] a node run against the replay gets to finish after SIGINT (above its drain limit)
NODE_STOP_TIMEOUT = 25.0


def node_specs_from_description(description: dict, names: list[str], machine_file: Path | None = None,
                                dt: float | None = None) -> dict[str, NodeSpec]:
    """The nodes to run against a bag, as they were when it was recorded.

    A node the description does not record (a bag from elsewhere) gets the stage's
    defaults with the recording's own nominal model: ``machine_file`` (the description's
    machine written out, see :func:`described_machine`) or the plant's recorded machine
    name, and the recording's period ``dt`` (the description's ``dt``, else the argument).

    Raises
    ------
    RigError
        A node that cannot run against a recording, an unknown node, or no machine at all.
    """
    nodes = description.get("nodes", {}) or {}
    out = {}
    for name in names:
        if name in ("plant", "scenario"):
            raise RigError(f"replay --run: {name} produces what the bag already holds; "
                           f"run estimators or the supervisor against it")
        recorded = nodes.get(name, {})
        key = (recorded.get("package"), recorded.get("executable"))
        if key in EXECUTABLES:
            out[name] = NodeSpec(key[0], key[1], EXECUTABLES[key], dict(recorded.get("parameters", {})))
            continue
        if name not in STAGES:
            raise RigError(f"replay --run: unknown node {name!r}; can run: "
                           f"{', '.join(n for n in STAGES if n not in ('plant', 'scenario'))}")
        params = {"dt": description.get("dt", dt if dt is not None else 1e-4)}
        machine = nodes.get("plant", {}).get("parameters", {}).get("machine")
        if machine:
            params["machine"] = machine
        elif machine_file is not None:
            params["machine"] = str(machine_file)
        elif "machine" in {p.name for p in _stage_params(name)}:
            raise RigError(f"replay --run {name}: the bag names no machine (its description has "
                           f"neither nodes.plant nor a machine mapping), and {name} needs its "
                           f"nominal model; add the description (the contract's sidecar keys under "
                           f"'machine') to the bag")
        out[name] = NodeSpec(*STAGES[name], config=params)
    return out


def _stage_params(name: str):
    """The parameter specs of the stage a node name runs."""
    return NodeSpec(*STAGES[name], config={}).stage_class().PARAMS


def described_machine(description: dict, bag: Path) -> dict | None:
    """The machine mapping of a bag's description (sidecar keys), validated; None if none.

    Raises
    ------
    ParameterError
        The description's machine does not validate.
    """
    from .bagio import Recording

    rec = Recording(bag, "bag", {}, {}, {}, description)
    spec = rec.machine
    return None if spec is None else spec.to_mapping()


def recorded_period(bag: Path, key: str = "phase_currents") -> float | None:
    """Median stamp period [s] of a topic of the bag (None if it has fewer than 2 samples)."""
    import warnings

    import numpy as np

    from .bagio import BagWarning, read_bag

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagWarning)
        rec = read_bag(bag, topics=[key])
    if not rec.has(key) or len(rec.topic(key)) < 2:
        return None
    return float(np.median(np.diff(rec.topic(key).t_ns))) * 1e-9


def replay(bag: Path, run_nodes: list[str] | None = None, out: Path | None = None,
           rate: float = 0.0, topics: str | None = None, timeout: float = 600.0,
           log_dir: Path | None = None, domain_id: int | None = None) -> str:
    """Replay ``bag``; run ``run_nodes`` against it; record into ``out``. Returns a summary."""
    bag = Path(bag)
    description = read_description(bag)           # BagError if missing / not a bag
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="rig-replay-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    recorded = description.get("nodes", {}) or {}
    unrecorded = [n for n in run_nodes or [] if n not in recorded]
    machine_file = dt = None
    if unrecorded:   # a bag from elsewhere: its own machine and period configure the nodes
        machine = described_machine(description, bag)
        if machine is not None:
            machine_file = log_dir / "machine.yaml"
            machine_file.write_text(yaml.safe_dump(machine, sort_keys=False))
        if "dt" not in description:
            dt = recorded_period(bag)
    specs = node_specs_from_description(description, run_nodes or [], machine_file, dt)
    stages = {n: s.stage_class()(s.config) for n, s in specs.items()}
    consumers = defaultdict(int)
    for st in stages.values():
        for spec in st.active_inputs():
            consumers[spec.key] += 1
    if topics:
        keys = [k.strip() for k in topics.split(",") if k.strip()]
    elif stages:
        keys = ["clock"] + sorted(k for k in consumers if k != "clock")
    else:
        keys = list(DEFAULT_KEYS)
    present = bag_topics(bag)
    in_bag = resolve_topics(bag, [spec.key for st in stages.values() for spec in st.active_inputs()])
    for name, st in stages.items():
        for spec in st.active_inputs():
            if not spec.optional and not in_bag.get(spec.key):
                raise BagError(f"bag {bag} lacks required topic {TOPICS[spec.key].name()} "
                               f"({TOPICS[spec.key].msg_type}, needed by {name}); "
                               f"it has: {', '.join(sorted(present))}")
    record = out is not None
    if domain_id is None:
        domain_id = procs.domain_from_env()   # the user's domain if set, else a private one
    lease = domain_id is None
    did = procs.free_domain_id() if lease else domain_id
    env = procs.clean_env(did)
    params = {}
    for name, st in stages.items():
        p = dict(specs[name].config)
        p["expected_subscribers"] = ",".join(f"{k}=1" for k in st.OUTPUTS) if record else \
            ",".join(f"{k}=0" for k in st.OUTPUTS)
        params[f"/{name}"] = {"ros__parameters": p}
    params_file = log_dir / "params.yaml"
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    started = {}
    t0 = time.monotonic()
    try:
        if record:
            desc = dict(description)
            desc["replay_of"] = str(bag)
            desc["replayed_nodes"] = sorted(specs)
            desc_file = log_dir / "description.yaml"
            desc_file.write_text(yaml.safe_dump(desc, sort_keys=False))
            rec_keys = set(keys) | {k for st in stages.values() for k in st.OUTPUTS} | {"diagnostics"}
            started["recorder"] = procs.start_process(
                resolve("drive_rig", "recorder") + [
                    "--ros-args", "-p", f"output:={out}", "-p", f"description_file:={desc_file}",
                    "-p", f"topics:={','.join(sorted(rec_keys))}"]
                + (["-p", "expected_nodes:=" + ",".join(f"/{n}" for n in specs)] if specs else []),
                env, log_dir / "recorder.log")
        for name, spec in specs.items():
            started[name] = procs.start_process(
                resolve(spec.package, spec.executable) + [
                    "--ros-args", "--params-file", str(params_file), "-r", f"__node:={name}"],
                env, log_dir / f"{name}.log")
        # every consumer of a replayed topic (the nodes, the recorder) must be matched first
        # (replaying for someone else's nodes: wait up to match_timeout for one reader each)
        # (the readers are processes started just now: on a loaded machine they can take longer
        # than the node's default 10 s to come up, and what is published before is lost)
        wait = ["-p", "expected_subscribers:=" + ",".join(
            f"{k}={consumers.get(k, 0) + (1 if record else 0)}" for k in keys),
            "-p", f"match_timeout:={MATCH_TIMEOUT}"] if (record or stages) else []
        started["replay"] = procs.start_process(
            resolve("drive_rig", "replay") + [
                "--ros-args", "-p", f"bag:={bag}", "-p", f"topics:={','.join(keys)}",
                "-p", f"rate:={float(rate)}"] + wait,
            env, log_dir / "replay.log")
        rp = started["replay"]
        deadline = time.monotonic() + timeout
        while rp.poll() is None:
            if time.monotonic() > deadline:
                raise RigError(f"replay of {bag} did not finish within {timeout:.0f} s (logs in {log_dir})")
            time.sleep(0.05)
        if rp.returncode != 0:
            raise RigError(f"replay failed: {procs.read_log_tail(log_dir / 'replay.log', 800).strip()}")
        # give the nodes a moment to process the tail of the stream
        time.sleep(0.5)
    finally:
        nodes = [p for n, p in started.items() if n not in ("recorder", "replay")]
        for p in nodes:
            procs.interrupt(p)
        for p in nodes:
            # a node drains its backlog before it goes (drive_ros.main.drain, up to 20 s; on a
            # loaded machine it may still be waiting for its output to be matched): let it
            procs.stop_process(p, timeout=NODE_STOP_TIMEOUT)
        if "replay" in started:
            procs.stop_process(started["replay"], timeout=5.0)
        if "recorder" in started:
            procs.stop_process(started["recorder"], timeout=procs.RECORDER_STOP_GRACE_S)
        if lease:
            procs.release_domain_id(did)
    lines = [f"replayed {bag} ({', '.join(keys)}) in {time.monotonic() - t0:.1f} s"]
    if specs:
        lines.append(f"  ran: {', '.join(specs)}")
    if record:
        text = (log_dir / "recorder.log").read_text(errors="replace")
        if started["recorder"].returncode not in (0, 3):   # 3: recorded, but counts disagree
            raise RigError(f"replay of {bag}: the recorder failed (exit {started['recorder'].returncode}): "
                           f"{procs.read_log_tail(log_dir / 'recorder.log', 800).strip()}")
        i = text.find("recorder: ")
        lines.append("  " + (text[i:].strip() if i >= 0 else text[-1500:]).replace("\n", "\n  "))
        lines.append(f"  new bag: {out}")
    return "\n".join(lines)
