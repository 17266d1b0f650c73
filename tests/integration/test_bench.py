"""`rig bench` runs and reports every ratio (no assertion on speed: timings are noisy here)."""

import re

import pytest

from tests.rigcli import run_rig

pytestmark = pytest.mark.integration


def test_bench_reports_every_measurement(tmp_path):
    rc, out = run_rig(["bench", "--quick"], tmp_path / "bench.log")
    assert rc == 0, out
    for label in ("ping-pong", "lockstep loop", "lockstep graph, 5 node processes",
                  "lockstep graph + recorder", "in one container process", "container + recorder process",
                  "composed", "gym-electric-motor DC env",
                  "composed / gym-electric-motor"):
        assert label in out, f"bench output lacks {label!r}:\n{out}"
    ratios = [float(x) for x in re.findall(r"-> ([0-9.]+) (?:of ping-pong )?per hop", out)]
    assert len(ratios) == 5 and all(r > 0 for r in ratios), out
    assert "recorder: complete" in out, "the recorded bench run lost messages:\n" + out
