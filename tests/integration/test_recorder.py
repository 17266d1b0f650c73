"""The recorder closes a readable bag on SIGTERM and SIGINT, and says what it wrote."""

import signal
import time
from pathlib import Path

import pytest

from drive_rig import procs
from drive_rig.bagio import read_bag

pytestmark = pytest.mark.integration


def _wait_for_log(path: Path, text: str, proc, timeout: float = 300.0) -> None:
    """Until ``text`` is in the log (the bound only catches a hung process)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        assert proc.poll() is None, f"exited with {proc.returncode}:\n{path.read_text(errors='replace')}"
        time.sleep(0.05)
    pytest.fail(f"{path.name}: no {text!r} within {timeout:.0f} s")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_recorder_closes_the_bag_on_a_signal(tmp_path, sig):
    did = procs.free_domain_id()
    try:
        env = procs.clean_env(did)
        desc = tmp_path / "desc.yaml"
        desc.write_text("scenario: by_hand\nseed: 7\n")
        bag = tmp_path / "bag"
        rec = procs.start_process([procs.python_executable(), "-m", "drive_rig.cli", "record",
                                   "-o", str(bag), "--description", str(desc)],
                                  env, tmp_path / "recorder.log")
        # the recorder's subscriptions exist once it says so; the replay then waits for them
        # to match (its match_timeout) before it publishes
        _wait_for_log(tmp_path / "recorder.log", "recording ", rec)
        # something to record: the committed reference bag, republished
        ref = Path(__file__).resolve().parents[2] / "bags" / "reference" / "load_step"
        rp = procs.start_process([procs.python_executable(), "-m", "drive_rig.cli", "replay", str(ref),
                                  "--topics", "clock,phase_currents,shaft"],
                                 env, tmp_path / "replay.log")
        rp.wait(timeout=120)
        assert rp.returncode == 0, (tmp_path / "replay.log").read_text()
        # the replay exited once every sample was acknowledged: they are in the recorder's
        # queue, and the recorder writes what is queued before it closes (no sleep needed)
        rec.send_signal(sig)
        rec.wait(timeout=120)
        out = (tmp_path / "recorder.log").read_text()
        assert "recorder: " in out and "Traceback" not in out, out
        r = read_bag(bag)
        assert r.description["seed"] == 7
        n = len(read_bag(ref, topics=["phase_currents"]).topic("phase_currents").t)
        assert len(r.topic("phase_currents").t) == n      # every replayed sample
        assert "rig.recording" in r.custom_data
    finally:
        procs.release_domain_id(did)
