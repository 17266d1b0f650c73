"""Bad input to a node or to the rig CLI: exit status 2, one clear line, no traceback.

Every case runs the venv's ``rig`` as a real process (``rig node PKG EXE --ros-args ...``
execs the node the way ``ros2 run`` would) with procs.clean_env and its own domain id.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.rigcli import HANG_S, run_rig

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / ".venv" / "bin" / "rig"
TIMEOUT_S = HANG_S


def _run_rig(args: list[str], log: Path) -> tuple[int, str]:
    return run_rig(args, log, timeout=TIMEOUT_S)


def _one_line_error(args: list[str], log: Path) -> str:
    rc, out = _run_rig(args, log)
    assert "Traceback" not in out, f"rig {' '.join(args)} printed a traceback:\n{out}"
    assert rc == 2, f"rig {' '.join(args)}: exit code {rc}, expected 2:\n{out}"
    # rcl itself logs "[ERROR] [...] [rcl]: Failed to parse global arguments" before
    # returning the error the node then reports in its own words
    lines = [ln for ln in out.splitlines() if ln.strip() and "] [rcl]: " not in ln]
    assert len(lines) == 1, f"rig {' '.join(args)}: expected one line, got {len(lines)}:\n{out}"
    assert "error" in lines[0].lower(), out
    return lines[0]


def _overrides(section: str, name: str, value) -> str:
    # The single quotes are part of the argument: rcl parses a -p value as YAML, and a
    # quoted scalar makes the JSON text a string parameter (shell: -p "machine_overrides:='...'").
    return f"""machine_overrides:='{{"{section}": {{"{name}": {value}}}}}'"""


CASES = {
    "plant_unknown_machine": (
        ["node", "drive_plant", "dc_plant", "--ros-args", "-p", "machine:=nope"],
        ["'nope'", "machine", "festo_emms_as_70"]),
    "plant_negative_resistance": (
        ["node", "drive_plant", "dc_plant", "--ros-args", "-p", _overrides("parameters", "R", -1)],
        ["parameters.R", "-1"]),
    "plant_zero_inertia": (
        ["node", "drive_plant", "dc_plant", "--ros-args", "-p", _overrides("parameters", "J", 0)],
        ["parameters.J", "0"]),
    "controller_unknown_kind": (
        ["node", "drive_control", "dc_controller", "--ros-args", "-p", "controller:=fuzzy"],
        ["fuzzy", "controller"]),
    "node_unknown_package": (
        ["node", "no_such_pkg", "dc_plant"],
        ["no_such_pkg", "drive_plant dc_plant", "drive_control dc_controller",
         "drive_protection supervisor"]),
    "node_unknown_executable": (
        ["node", "drive_plant", "no_such_exe"],
        ["no_such_exe", "drive_plant", "dc_plant"]),
    "inspect_missing_bag": (
        ["inspect", "/no/such/bag"],
        ["/no/such/bag"]),
    "run_unknown_scenario": (
        ["run", "nope"],
        ["'nope'", "scenario", "speed_step"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_gives_one_line_error(case, tmp_path):
    args, must_name = CASES[case]
    line = _one_line_error(args, tmp_path / f"{case}.log")
    for s in must_name:
        assert s in line, f"{case}: error line does not name {s!r}: {line}"


def test_unparseable_ros_args_value_gives_one_line_error(tmp_path):
    # an unquoted YAML mapping is not a valid parameter value for rcl
    args = ["node", "drive_plant", "dc_plant", "--ros-args", "-p",
            'machine_overrides:={"parameters": {"R": -1}}']
    line = _one_line_error(args, tmp_path / "unparseable.log")
    assert "machine_overrides" in line, line
