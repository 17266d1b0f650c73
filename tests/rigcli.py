"""Run the ``rig`` command line as a user would: own process, own ROS domain, output kept."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from drive_rig import procs

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / ".venv" / "bin" / "rig"
# How long a command may take before a test calls it hung. It bounds a hang only and never
# judges speed: a command that takes 10 s on an idle machine can take minutes on a loaded one.
HANG_S = 900.0


def run_rig(args: list[str], log: Path, timeout: float = HANG_S) -> tuple[int, str]:
    """``rig ARGS`` in a private ROS_DOMAIN_ID; returns (exit code, stdout+stderr)."""
    did = procs.free_domain_id()
    try:
        p = procs.start_process([str(RIG), *args], procs.clean_env(did), log)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            procs.stop_process(p)
            pytest.fail(f"rig {' '.join(args)} did not exit within {timeout:.0f} s:\n"
                        f"{procs.read_log_tail(p)}")
        finally:
            if p.poll() is None:
                procs.stop_process(p)
    finally:
        procs.release_domain_id(did)
    return p.returncode, log.read_text(errors="replace")
