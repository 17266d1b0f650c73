"""``colcon build`` of src/ with the venv's colcon gives the ament layout ``ros2 run`` expects.

The build runs from the sources in place (nothing copied) into a temporary build/install/log
base, so nothing is written into the repository. The built executables are then started
from the install space with the environment a sourced ``install/setup.bash`` gives
(PYTHONPATH = each package's site-packages, AMENT_PREFIX_PATH = each install/<pkg>).
"""

from __future__ import annotations

import os
import re
import subprocess
import time
from pathlib import Path

import pytest

from drive_rig import procs
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
VENV_BIN = ROOT / ".venv" / "bin"
COLCON = VENV_BIN / "colcon"

PACKAGES = ["drive_core", "drive_ros", "drive_plant", "drive_control", "drive_estimators",
            "drive_protection", "drive_rig"]
EXECUTABLES = {
    "drive_plant": ["dc_plant"],
    "drive_control": ["dc_controller"],
    "drive_estimators": ["load_torque_observer"],
    "drive_protection": ["supervisor"],
    "drive_rig": ["scenario", "recorder", "replay", "rig"],
}
BUILD_HANG_S = 1800.0   # catches a hung build; how fast it builds is not a test verdict
BOOTSTRAP_VARS = ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH")


def _plain_env(**extra: str) -> dict[str, str]:
    """os.environ without the ROS wheels' bootstrap variables, venv bin first on PATH."""
    env = {k: v for k, v in os.environ.items() if k not in BOOTSTRAP_VARS}
    env["PATH"] = os.pathsep.join([str(VENV_BIN), env.get("PATH", "")])
    env.update(extra)
    return env


def _ensure_colcon() -> None:
    if COLCON.exists():
        return
    pins = [ln.strip() for ln in (ROOT / "requirements.txt").read_text().splitlines()
            if ln.strip().lower().startswith("colcon")]
    assert pins, "no colcon pins in requirements.txt"
    r = subprocess.run([str(VENV_BIN / "python"), "-m", "pip", "install", "-q",
                        "--disable-pip-version-check", *pins],
                       env=_plain_env(), capture_output=True, text=True, timeout=HANG_S)
    assert r.returncode == 0 and COLCON.exists(), f"installing colcon failed:\n{r.stdout}\n{r.stderr}"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Run the colcon build once for the module; return (tmp dir, install dir, seconds)."""
    _ensure_colcon()
    tmp = tmp_path_factory.mktemp("colcon")
    in_repo = [ROOT / "build", ROOT / "install", ROOT / "log",
               ROOT / "src" / "build", ROOT / "src" / "install", ROOT / "src" / "log"]
    existed = {p for p in in_repo if p.exists()}
    argv = [str(COLCON), "--log-base", str(tmp / "log"),
            "build", "--base-paths", str(ROOT / "src"),
            "--build-base", str(tmp / "build"), "--install-base", str(tmp / "install"),
            "--executor", "parallel", "--parallel-workers", "2",
            "--event-handlers", "console_direct-", "console_stderr-", "status-",
            "desktop_notification-", "terminal_title-"]
    # COLCON_HOME in tmp: no user defaults.yaml or mixins change the build
    env = _plain_env(COLCON_HOME=str(tmp / "colcon_home"))
    t0 = time.monotonic()
    r = subprocess.run(argv, cwd=tmp, env=env, capture_output=True, text=True,
                       timeout=BUILD_HANG_S)
    elapsed = time.monotonic() - t0
    assert r.returncode == 0, (f"colcon build failed (rc={r.returncode}, {elapsed:.1f} s):\n"
                               f"{r.stdout[-4000:]}\n{r.stderr[-4000:]}")
    created = [str(p) for p in in_repo if p.exists() and p not in existed]
    assert not created, f"colcon wrote into the repository: {created}"
    print(f"colcon build: {elapsed:.1f} s")
    return tmp, tmp / "install", elapsed


def _sourced_env(install: Path, domain_id: int) -> dict[str, str]:
    """What ``source install/setup.bash`` adds, over procs.clean_env."""
    site = sorted(str(p) for p in install.glob("*/lib/python3*/site-packages"))
    prefixes = [str(install / p) for p in PACKAGES]
    base = procs.clean_env(domain_id)
    return procs.clean_env(domain_id, extra={
        "PYTHONPATH": os.pathsep.join(site + [p for p in [base.get("PYTHONPATH", "")] if p]),
        "AMENT_PREFIX_PATH": os.pathsep.join(
            prefixes + [p for p in [base.get("AMENT_PREFIX_PATH", "")] if p]),
    })


def _run_logged(argv, env, log, timeout=HANG_S) -> tuple[int, str]:
    p = procs.start_process(argv, env, log)
    try:
        p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        procs.stop_process(p)
        pytest.fail(f"{argv} did not exit within {timeout} s:\n{procs.read_log_tail(p)}")
    finally:
        if p.poll() is None:
            procs.stop_process(p)
    return p.returncode, Path(log).read_text(errors="replace")


def test_build_is_complete(built):
    _, install, elapsed = built
    for pkg in PACKAGES:
        marker = install / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg
        assert marker.is_file(), f"missing ament index marker {marker}"
        assert (install / pkg / "share" / pkg / "package.xml").is_file(), f"{pkg}: no package.xml"
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            path = install / pkg / "lib" / pkg / exe
            assert path.is_file(), f"missing executable {path}"
            assert os.access(path, os.X_OK), f"{path} is not executable"
    assert (install / "setup.bash").is_file()


def test_install_space_code_is_what_runs(built):
    """With the sourced environment, modules and executables resolve into install/."""
    tmp, install, _ = built
    did = procs.free_domain_id()
    try:
        env = _sourced_env(install, did)
        code = ("import importlib, sys\n"
                "from drive_rig import runner\n"
                f"for m in {PACKAGES!r}:\n"
                "    print('module', m, importlib.import_module(m).__file__)\n"
                "print('resolve', runner.resolve('drive_plant', 'dc_plant')[-1])\n")
        rc, out = _run_logged([str(VENV_BIN / "python"), "-c", code], env, tmp / "where.log")
    finally:
        procs.release_domain_id(did)
    assert rc == 0, out
    lines = [ln.split(" ", 2) for ln in out.splitlines() if ln.startswith(("module ", "resolve "))]
    assert len(lines) == len(PACKAGES) + 1, out
    for kind, *rest in lines:
        path = rest[-1]
        assert path.startswith(str(install) + os.sep), f"{kind} {rest[0]} resolved outside install/: {path}"


def test_installed_plant_rejects_unknown_machine(built):
    """The installed dc_plant, started as ``ros2 run`` would, fails cleanly on a bad machine."""
    tmp, install, _ = built
    exe = install / "drive_plant" / "lib" / "drive_plant" / "dc_plant"
    did = procs.free_domain_id()
    try:
        rc, out = _run_logged([str(exe), "--ros-args", "-p", "machine:=no_such_machine"],
                              _sourced_env(install, did), tmp / "dc_plant.log")
    finally:
        procs.release_domain_id(did)
    assert "Traceback" not in out, out
    assert rc == 2, f"exit code {rc}:\n{out}"
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line, got:\n{out}"
    assert "no_such_machine" in lines[0] and "error" in lines[0].lower(), out


def test_installed_rig_lists_installed_executables(built):
    tmp, install, _ = built
    exe = install / "drive_rig" / "lib" / "drive_rig" / "rig"
    did = procs.free_domain_id()
    try:
        rc, out = _run_logged([str(exe), "list"], _sourced_env(install, did), tmp / "rig_list.log")
    finally:
        procs.release_domain_id(did)
    assert "Traceback" not in out, out
    assert rc == 0, f"exit code {rc}:\n{out}"
    assert re.search(r"^\s*drive_plant:.*\bdc_plant\b", out, re.M), out
    for pkg, exes in EXECUTABLES.items():
        line = re.search(rf"^\s*{pkg}:(.*)$", out, re.M)
        assert line, f"{pkg} not listed:\n{out}"
        for e in exes:
            assert re.search(rf"\b{e}\b", line.group(1)), f"{pkg} {e} not listed:\n{out}"
