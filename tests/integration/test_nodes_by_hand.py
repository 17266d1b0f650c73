"""docs/running-nodes.md works as written: nodes started one by one, as a ROS user would.

The commands are read from the page itself (the bash blocks of its "Worked example" and "A
parameter file" sections, split as a shell would with ``shlex``) and started as separate
processes with ``procs.start_process``: ``rig`` is the venv's, the working directory a
temporary one (so ``bags/...`` lands there), the environment ``procs.clean_env`` with a leased
domain id (the page's ``export ROS_DOMAIN_ID=... ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
As the page says: wait for the plant to exit, Ctrl-C (SIGINT) the other nodes, then the
recorder; the bag must then hold every sample and the recorder say ``recorder: complete``.

The parameter tables of the page are checked against the stages' ``param_specs()`` and the
node shell's ``SHELL_PARAMS``/``MASTER_PARAMS``.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from drive_rig import procs
from drive_rig.bagio import read_bag

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / ".venv" / "bin" / "rig"
DOC = ROOT / "docs" / "running-nodes.md"
# bounds that catch a hung process; they do not judge speed (a loaded machine is slow)
PLANT_TIMEOUT_S = 600.0
STOP_TIMEOUT_S = 60.0       # SIGINT to exit: a node acknowledges its samples, then goes

LOOP_TOPICS = ("clock", "phase_currents", "phase_voltages", "shaft", "voltage_command",
               "current_reference", "protection_limits", "load_torque_estimate")
AHEAD_TOPICS = ("speed_reference", "load_torque_command")   # the scenario runs one period ahead
ROLES = ["recorder", "dc_plant", "dc_controller", "supervisor", "load_torque_observer", "scenario"]


# -- reading the page ---------------------------------------------------------------------

def _section(heading: str) -> str:
    text = DOC.read_text()
    start = text.find(f"\n## {heading}\n")
    assert start >= 0, f"{DOC.name}: no section '## {heading}'"
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else len(text)]


def _blocks(section: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", section, re.S)


def _commands(section: str) -> list[list[str]]:
    """Every ``rig ...`` command of the section's bash blocks, as argv (``rig`` = the venv's)."""
    out = []
    for block in _blocks(section, "bash"):
        for line in block.replace("\\\n", " ").splitlines():
            if line.startswith("rig "):
                argv = shlex.split(line, comments=True)
                out.append([str(RIG), *argv[1:]])
    return out


def _role(argv: list[str]) -> str:
    if argv[1] == "record":
        return "recorder"
    assert argv[1] == "node", argv
    return argv[3]


# -- running the commands -----------------------------------------------------------------

def _run_by_hand(commands: list[list[str]], cwd: Path) -> dict:
    """Start the commands in order; wait for the plant; stop the nodes, then the recorder."""
    assert [_role(a) for a in commands] == ROLES, [_role(a) for a in commands]
    did = procs.free_domain_id()
    env = procs.clean_env(did)
    started: dict[str, subprocess.Popen] = {}
    stopped: dict[str, str] = {}
    t0 = time.monotonic()
    try:
        for argv in commands:
            role = _role(argv)
            started[role] = procs.start_process(argv, env, cwd / "logs" / f"{role}.log", cwd=cwd)
        plant = started["dc_plant"]
        deadline = time.monotonic() + PLANT_TIMEOUT_S
        while plant.poll() is None:
            for role, p in started.items():
                if p.poll() is not None:
                    pytest.fail(f"{role} exited (code {p.returncode}) before the plant finished:\n"
                                f"{procs.read_log_tail(p, 1500)}")
            if time.monotonic() > deadline:
                logs = "\n".join(f"--- {r}:\n{procs.read_log_tail(p, 600)}" for r, p in started.items())
                pytest.fail(f"the plant did not finish within {PLANT_TIMEOUT_S:.0f} s:\n{logs}")
            time.sleep(0.05)
        run_s = time.monotonic() - t0
        nodes = {r: p for r, p in started.items() if r not in ("recorder", "dc_plant")}
        for p in nodes.values():
            procs.interrupt(p)                      # Ctrl-C in terminals 3 to 6
        for role, p in nodes.items():
            stopped[role] = procs.stop_process(p, timeout=STOP_TIMEOUT_S)
        stopped["recorder"] = procs.stop_process(started["recorder"], timeout=STOP_TIMEOUT_S)   # terminal 1
    finally:
        for p in started.values():
            if p.poll() is None:
                procs.stop_process(p, timeout=2.0)
        procs.release_domain_id(did)
    return {"procs": started, "stopped": stopped, "run_s": run_s,
            "logs": {r: p.log_path.read_text(errors="replace") for r, p in started.items()}}


def _check_complete(run: dict, bag: Path, n: int, dt_ns: int):
    logs = run["logs"]
    plant = run["procs"]["dc_plant"]
    assert plant.returncode == 0, f"plant exited with {plant.returncode}:\n{logs['dc_plant'][-1500:]}"
    assert f"finished: {n - 1} periods" in logs["dc_plant"], logs["dc_plant"][-1500:]
    # SIGINT was enough for every node, and none reported a lost input
    assert all(how in ("SIGINT", "exited") for how in run["stopped"].values()), run["stopped"]
    for role, text in logs.items():
        assert "Traceback" not in text, f"{role}:\n{text[-2000:]}"
        assert " lost" not in text, f"{role} lost an input:\n{text[-2000:]}"
    assert "recorder: complete" in logs["recorder"], logs["recorder"][-3000:]
    assert "LOST" not in logs["recorder"], logs["recorder"][-3000:]
    rec = read_bag(bag)
    for key in LOOP_TOPICS:
        t = rec.topic(key).t_ns
        assert len(t) == n, f"{key}: {len(t)} samples, expected {n}"
        assert np.array_equal(t, np.arange(n) * dt_ns), f"{key}: stamps are not k * dt"
    for key in AHEAD_TOPICS:
        t = rec.topic(key).t_ns
        assert np.array_equal(t, np.arange(n + 1) * dt_ns), f"{key}: stamps are not k * dt"
    return rec


def test_worked_example_six_terminals(tmp_path):
    commands = _commands(_section("Worked example: six terminals"))
    plant = next(a for a in commands if _role(a) == "dc_plant")
    assert "duration:=0.2" in plant and "exit_on_finish:=true" in plant, plant
    run = _run_by_hand(commands, tmp_path)
    rec = _check_complete(run, tmp_path / "bags" / "by_hand", n=2001, dt_ns=100_000)
    ref = rec.topic("speed_reference")
    assert ref.velocity[-1] == pytest.approx(200.0)
    shaft = rec.topic("shaft")
    assert np.mean(shaft.velocity[shaft.t > 0.15]) == pytest.approx(200.0, rel=0.05)
    assert np.all(rec.topic("protection_limits").y >= 0.5)
    print(f"by hand, six terminals: {run['run_s']:.1f} s to the plant's exit")


def test_parameter_file_run(tmp_path):
    section = _section("A parameter file")
    (yaml_text,) = _blocks(section, "yaml")
    (tmp_path / "rig.yaml").write_text(yaml_text)
    commands = _commands(section)
    for argv in commands[1:]:
        assert argv[-2:] == ["--params-file", "rig.yaml"], argv
    run = _run_by_hand(commands, tmp_path)
    # the file's values took effect in every node: dt = 0.2 ms (/**), 0.1 s, a 150 rad/s step
    rec = _check_complete(run, tmp_path / "bags" / "by_hand_file", n=501, dt_ns=200_000)
    ref = rec.topic("speed_reference")
    assert ref.velocity[0] == 0.0 and ref.velocity[-1] == pytest.approx(150.0)
    shaft = rec.topic("shaft")
    assert shaft.velocity[-1] == pytest.approx(150.0, rel=0.1)


def test_container_run_with_the_parameter_file(tmp_path):
    """The page's container command: the recorder, then the five nodes in one process; the
    container exits by itself when the plant has finished (``exit_on_finish``)."""
    (yaml_text,) = _blocks(_section("A parameter file"), "yaml")
    (tmp_path / "rig.yaml").write_text(yaml_text)
    record, container = _commands(_section("All nodes in one container process"))
    assert _role(record) == "recorder" and container[2:4] == ["drive_rig", "container"], container
    did = procs.free_domain_id()
    env = procs.clean_env(did)
    try:
        rec_p = procs.start_process(record, env, tmp_path / "logs" / "recorder.log", cwd=tmp_path)
        box = procs.start_process(container, env, tmp_path / "logs" / "container.log", cwd=tmp_path)
        deadline = time.monotonic() + PLANT_TIMEOUT_S
        while box.poll() is None:
            if time.monotonic() > deadline:
                pytest.fail(f"the container did not finish:\n{procs.read_log_tail(box, 1500)}")
            time.sleep(0.05)
        stopped = procs.stop_process(rec_p, timeout=STOP_TIMEOUT_S)
    finally:
        for p in (rec_p, box):
            if p.poll() is None:
                procs.stop_process(p, timeout=2.0)
        procs.release_domain_id(did)
    logs = {"dc_plant": box.log_path.read_text(errors="replace"),
            "recorder": rec_p.log_path.read_text(errors="replace")}
    assert box.returncode == 0, logs["dc_plant"][-1500:]
    run = {"procs": {"dc_plant": box}, "stopped": {"recorder": stopped}, "logs": logs}
    rec = _check_complete(run, tmp_path / "bags" / "by_hand_container", n=501, dt_ns=200_000)
    assert rec.topic("speed_reference").velocity[-1] == pytest.approx(150.0)


# -- the parameter tables -----------------------------------------------------------------

def _fmt(v) -> str:
    if isinstance(v, bool):
        return "`true`" if v else "`false`"
    if isinstance(v, str):
        return f"`{v}`" if v else "`''`"
    if isinstance(v, float):
        return f"`{v:g}`"
    return f"`{v}`"


def _table(specs) -> str:
    kinds = {bool: "bool", int: "integer", float: "double", str: "string"}
    rows = ["| parameter | type | default | meaning |", "|---|---|---|---|"]
    rows += [f"| `{p.name}` | {kinds[type(p.default)]} | {_fmt(p.default)} | {p.description} |"
             for p in specs]
    return "\n".join(rows) + "\n"


def test_parameter_tables_match_the_param_specs():
    from drive_ros.shell_params import MASTER_PARAMS, SHELL_PARAMS
    from drive_rig.scenarios import STAGES, NodeSpec

    text = DOC.read_text()
    for pkg, exe, stage in STAGES.values():
        cls = NodeSpec(pkg, exe, stage, {}).stage_class()
        heading = f"### `{pkg} {exe}` (node `/{cls.name}`)\n\n"
        assert heading in text, f"no section {heading.strip()!r}"
        assert heading + _table(cls.param_specs()) in text, f"{pkg} {exe}: table differs from param_specs()"
    assert _table(SHELL_PARAMS) in text, "shell parameter table differs from SHELL_PARAMS"
    assert _table(MASTER_PARAMS) in text, "master parameter table differs from MASTER_PARAMS"
