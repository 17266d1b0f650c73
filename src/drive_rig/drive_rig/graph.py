"""The graph run: every node of a scenario as its own ROS process, plus the recorder.

The launcher (ROS's ``launch`` is not installable here) writes one parameter file for the
run, starts each node with ``--ros-args --params-file``, in its own process group, with a
private ``ROS_DOMAIN_ID`` and localhost-only discovery, and tells every publisher how
many subscribers to wait for (the stages declare their inputs, so the launcher knows the
graph). The plant exits when the scenario's duration is reached; the other nodes are
then stopped with SIGINT (each publishes its final counts), then the recorder, which
drains, checks that nothing was lost and closes the bag.
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from drive_core.errors import RigError
from drive_ros.shell_params import SHELL_KEYS

from . import procs
from .runner import resolve
from .scenarios import Scenario


@dataclass
class GraphResult:
    bag: Path | None
    returncodes: dict[str, int | None]
    logs: dict[str, Path]
    recorder_report: str = ""
    wall_time: float = 0.0
    stopped_with: dict[str, str] = field(default_factory=dict)


def expected_subscribers(scenario: Scenario, record: bool) -> dict[str, dict[str, int]]:
    """Per node, per output topic key: how many subscribers the graph has for it."""
    consumers = defaultdict(int)
    stages = {name: spec.stage_class()(spec.config) for name, spec in scenario.nodes.items()}
    for stage in stages.values():
        for spec in stage.active_inputs():
            consumers[spec.key] += 1
    extra = 1 if record else 0
    return {name: {key: consumers[key] + extra for key in stage.OUTPUTS}
            for name, stage in stages.items()}




def with_overrides(scenario: Scenario, overrides: dict | None) -> Scenario:
    """``scenario`` with per-node stage parameter overrides merged into its configs."""
    import dataclasses

    if not overrides:
        return scenario
    unknown = sorted(set(overrides) - set(scenario.nodes))
    if unknown:
        raise RigError(f"node overrides for unknown node(s) {', '.join(unknown)}; "
                       f"the run has: {', '.join(scenario.nodes)}")
    nodes = {}
    for name, spec in scenario.nodes.items():
        stage_part = {k: v for k, v in overrides.get(name, {}).items() if k not in SHELL_KEYS}
        nodes[name] = dataclasses.replace(spec, config={**spec.config, **stage_part})
    return dataclasses.replace(scenario, nodes=nodes)


def params_document(scenario: Scenario, record: bool, overrides: dict | None = None) -> dict:
    """The ``--params-file`` content: ``/<node>: ros__parameters: {...}``.

    Overrides are applied first, so the subscriber counts follow what the nodes will do.
    """
    scenario = with_overrides(scenario, overrides)
    expected = expected_subscribers(scenario, record)
    doc = {}
    for name, spec in scenario.nodes.items():
        params = dict(spec.config)
        params["expected_subscribers"] = ",".join(f"{k}={n}" for k, n in expected[name].items())
        if name == "plant":
            params.update(duration=scenario.duration, exit_on_finish=True)
        params.update({k: v for k, v in (overrides or {}).get(name, {}).items() if k in SHELL_KEYS})
        doc[f"/{name}"] = {"ros__parameters": params}
    return doc


def run_graph(scenario: Scenario, bag: Path | None, log_dir: Path | None = None,
              timeout: float = 600.0, domain_id: int | None = None,
              node_overrides: dict | None = None, on_started=None,
              container: bool = False) -> GraphResult:
    """Run ``scenario`` as a multi-process ROS graph; record into ``bag`` unless None.

    ``container``: the scenario's nodes in one process (drive_rig.container, one executor;
    the recorder stays a process of its own); ``logs`` and ``returncodes`` then name the
    container's log and exit code for every node. ``on_started(processes)`` is called once
    all processes are started (tests use it to kill a node mid-run), with the container
    under the key ``"container"``.
    """
    scenario = with_overrides(scenario, node_overrides)
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix=f"rig-{scenario.name}-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    if domain_id is None:
        domain_id = procs.domain_from_env()   # the user's domain if set, else a private one
    lease = domain_id is None
    did = procs.free_domain_id() if lease else domain_id
    env = procs.clean_env(did)
    params_file = log_dir / "params.yaml"
    params_file.write_text(yaml.safe_dump(params_document(scenario, bag is not None, node_overrides),
                                          sort_keys=False))
    started: dict[str, object] = {}
    logs: dict[str, Path] = {}
    result = GraphResult(bag=bag, returncodes={}, logs=logs)
    host: dict[str, str] = {}       # node name -> the process that hosts it
    t0 = time.monotonic()
    try:
        if bag is not None:
            desc_file = log_dir / "description.yaml"
            desc_file.write_text(yaml.safe_dump(scenario.describe(), sort_keys=False))
            argv = resolve("drive_rig", "recorder") + [
                "--ros-args", "-p", f"output:={bag}", "-p", f"description_file:={desc_file}",
                "-p", "expected_nodes:=" + ",".join(f"/{n}" for n in scenario.nodes)]
            logs["recorder"] = log_dir / "recorder.log"
            started["recorder"] = procs.start_process(argv, env, logs["recorder"])
        if container:
            argv = resolve("drive_rig", "container") + [
                f"{name}={spec.package}/{spec.executable}" for name, spec in scenario.nodes.items()] + [
                "--ros-args", "--params-file", str(params_file)]
            log = log_dir / "container.log"
            started["container"] = procs.start_process(argv, env, log)
            for name in scenario.nodes:
                logs[name], host[name] = log, "container"
        else:
            for name, spec in scenario.nodes.items():
                argv = resolve(spec.package, spec.executable) + [
                    "--ros-args", "--params-file", str(params_file), "-r", f"__node:={name}"]
                logs[name] = log_dir / f"{name}.log"
                started[name] = procs.start_process(argv, env, logs[name])
                host[name] = name
        if on_started is not None:
            on_started(started)
        plant = started[host["plant"]]
        deadline = time.monotonic() + timeout
        while plant.poll() is None:
            if time.monotonic() > deadline:
                raise RigError(f"graph run of {scenario.name} did not finish within {timeout:.0f} s "
                               f"(logs in {log_dir})")
            for name, p in started.items():
                if p is not plant and name != "recorder" and p.poll() is not None and p.returncode == 2:
                    raise RigError(f"node {name} refused to start: "
                                   f"{procs.read_log_tail(logs[name], 600).strip()}")
            time.sleep(0.05)
        if plant.returncode not in (0, None):
            raise RigError(f"{'container' if container else 'plant'} exited with code {plant.returncode}: "
                           f"{procs.read_log_tail(logs['plant'], 800).strip()}")
    finally:
        # stop the nodes first, all at once (each reports its final counts; stopping them
        # one by one would leave the supervisor watching a plant that has finished), the
        # recorder last
        nodes = {n: p for n, p in started.items() if n != "recorder"}
        for p in nodes.values():
            procs.interrupt(p)
        for name, p in nodes.items():
            result.stopped_with[name] = procs.stop_process(p, timeout=procs.NODE_STOP_GRACE_S)
        if "recorder" in started:
            result.stopped_with["recorder"] = procs.stop_process(started["recorder"],
                                                                 timeout=procs.RECORDER_STOP_GRACE_S)
        for name, p in started.items():
            result.returncodes[name] = p.returncode
        for name, h in host.items() if container else ():
            result.returncodes[name] = started[h].returncode
            result.stopped_with[name] = result.stopped_with.get(h, "")
        if lease:
            procs.release_domain_id(did)
        result.wall_time = time.monotonic() - t0
    if "recorder" in logs:
        text = logs["recorder"].read_text(errors="replace")
        start = text.find("recorder: ")
        result.recorder_report = text[start:].strip() if start >= 0 else text[-2000:]
    return result
