"""Wall-clock pacing of the plant (``pace:=realtime``, ``real_time_factor``) on the speed-step graph.

Every run is the multi-process graph with the recorder (``drive_rig.graph.run_graph``), the plant
overridden to ``pace: realtime``. The plant's own account of the paced part of the run (its
``finished: N periods, ..., W s wall`` log line, the one ``rig bench`` reads) is the measured
wall time; the launcher's total, which adds discovery and shutdown, is an independent lower
bound. A paced clock starts once every input of the plant has delivered a first sample (the
first sample between two new processes can take seconds: the graph coming up, not its pace).

Choice of period. All nodes share ``dt``. The default current loop (2 pi 300 rad/s) needs
``dt <= 0.53 ms``, and at 2 000 periods/s this 2-core machine's graph cannot keep up in real
time (lockstep manages a few hundred periods/s here). So the runs use ``dt = 2 ms`` with the
current-loop bandwidth lowered to 400 rad/s (``omega_c * dt = 0.8``): 500 periods/s at
``real_time_factor`` 1, 1 000 at 2.

Choice of factor. Whether the graph keeps up with a factor depends on how fast this machine is
at that moment (idle, this 2-core machine's five processes manage ~1.5x real time at this
period; with both cores busy, well under 1x). So the factor is not fixed: a first, unpaced
(lockstep) run measures what the graph manages now (its rate once every input had delivered,
from the same log line), and the paced runs use a quarter of that
(at most 1): a factor the graph keeps up with four times over. A paced run whose plant says it
could not keep up all the same (the load changed between the runs) is repeated once at a
quarter of its factor. A factor eight times what the graph manages checks the other side: time
stretches, nothing is lost, and the plant says so.

What realtime mode does (drive_ros/node.py ``_realtime_tick``): lockstep held to the wall
clock. A timer at ``dt / real_time_factor`` steps a period once it is due and its own inputs
have come, so each period applies its own command; if the graph cannot keep up, simulated
time stretches (and the plant says so).
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.bagio import Recording, read_bag
from drive_rig.graph import GraphResult, run_graph

pytestmark = pytest.mark.integration

DT = 2e-3
DT_NS = 2_000_000
GAINS = {"omega_c": 400.0}
SPEED = 200.0                  # speed_step's default reference [rad/s]
TICK_S = 0.02                  # the node shell's wall timer (drive_ros/node.py)
LOOP_TOPICS = ("clock", "phase_currents", "phase_voltages", "shaft", "voltage_command",
               "current_reference", "protection_limits", "load_torque_estimate")
AHEAD_TOPICS = ("speed_reference", "load_torque_command")   # the scenario runs one period ahead
FINISHED = re.compile(r"finished: (\d+) periods, t = ([0-9.]+) s, ([0-9.]+) s wall, [0-9.]+ periods/s"
                      r"(?: \(([0-9.]+) periods/s from period (\d+))?")


def _scenario(duration: float) -> scenarios.Scenario:
    sc = scenarios.make("speed_step", dt=DT, duration=duration)
    ctl = sc.nodes["controller"]
    nodes = {**sc.nodes,
             "controller": dataclasses.replace(ctl, config={**ctl.config, "gains": json.dumps(GAINS)})}
    return dataclasses.replace(sc, nodes=nodes)


@dataclass
class PacedRun:
    rtf: float | None          # None: lockstep (unpaced)
    duration: float
    graph: GraphResult
    rec: Recording
    plant_wall: float          # stepped part of the run, as the plant measured it [s]
    periods: int
    rate_up: float | None      # periods/s once every input of the plant had delivered

    @property
    def expected_wall(self) -> float:
        return self.duration / self.rtf

    @property
    def sim_per_wall(self) -> float:
        """Simulated s per wall s once the graph was up (the whole run's if never reported)."""
        return self.rate_up * DT if self.rate_up else self.duration / self.plant_wall


def _duration(periods: int) -> float:
    return periods * DT


def _run(tmp: Path, rtf: float | None, duration: float) -> PacedRun:
    # A reactive node that falls behind the paced plant can wait over 2 s for a sample the
    # transport has to repair; it would then declare the input lost (and the stages do not
    # survive a lost measurement, see the report). The pacing is what is tested here.
    patient = {"input_timeout": 30.0}
    plant = {} if rtf is None else {"pace": "realtime", "real_time_factor": rtf}
    overrides = {"plant": plant, "controller": patient, "supervisor": patient,
                 "load_torque_observer": patient}
    # the bound catches a hung graph, it does not judge speed: the paced part takes at most
    # ~12 s by construction (see _paced), a lockstep run of <= 0.6 s at most ~30 s loaded
    g = run_graph(_scenario(duration), tmp / "bag", log_dir=tmp / "logs", timeout=600,
                  node_overrides=overrides)
    log = g.logs["plant"].read_text(errors="replace")
    m = FINISHED.search(log)
    assert m, f"the plant did not report the end of its run:\n{log[-1500:]}"
    return PacedRun(rtf=rtf, duration=duration, graph=g, rec=read_bag(tmp / "bag"),
                    plant_wall=float(m.group(3)), periods=int(m.group(1)),
                    rate_up=float(m.group(4)) if m.group(4) else None)


def _kept_up(run: PacedRun) -> str | None:
    """The plant's own word (``/diagnostics``) if it could not keep up with the wall clock."""
    d = run.rec.topic("diagnostics")
    for arr in d.status:
        for st in arr:
            if "plant" in st["name"] and "cannot keep up" in st["message"]:
                return st["message"]
    return None


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory) -> PacedRun:
    """The unpaced graph: what it manages on this machine now (simulated s per wall s)."""
    return _run(tmp_path_factory.mktemp("lockstep"), rtf=None, duration=_duration(250))


@pytest.fixture(scope="module")
def sustainable(lockstep) -> float:
    """A real-time factor the graph keeps up with four times over (at most 1)."""
    return min(1.0, lockstep.sim_per_wall / 4.0)


def _paced(tmp: Path, rtf: float, wall: float) -> PacedRun:
    """A paced run of about ``wall`` s at ``rtf``; once more at ``rtf / 4`` if it fell behind."""
    for attempt in range(2):
        periods = max(150, int(round(wall * rtf / DT)))    # >= 0.3 s: the step settles
        run = _run(tmp / f"try{attempt}", rtf=rtf, duration=_duration(periods))
        if _kept_up(run) is None:
            return run
        rtf /= 4.0
    return run   # fell behind twice: _band names it


@pytest.fixture(scope="module")
def rt1(tmp_path_factory, sustainable) -> PacedRun:
    return _paced(tmp_path_factory.mktemp("rt1"), sustainable, wall=3.0)


@pytest.fixture(scope="module")
def rt2(tmp_path_factory, sustainable) -> PacedRun:
    # half the factor: twice the wall time per simulated second
    return _paced(tmp_path_factory.mktemp("rt2"), sustainable / 2.0, wall=3.0)


@pytest.fixture(scope="module")
def slow(tmp_path_factory, sustainable) -> PacedRun:
    # at most one period per wall tick of the node shell, as in lockstep
    return _paced(tmp_path_factory.mktemp("slow"), min(DT / TICK_S, sustainable), wall=3.0)


@pytest.fixture(scope="module")
def overloaded(tmp_path_factory, lockstep) -> PacedRun:
    # eight times what the unpaced graph managed: it cannot keep up, whatever this machine is
    return _run(tmp_path_factory.mktemp("over"), rtf=8.0 * lockstep.sim_per_wall,
                duration=_duration(150))


def _band(run: PacedRun) -> None:
    """A run that kept up takes ``duration / rtf`` of wall time.

    The plant steps a period only once it is due, and says it cannot keep up once it is
    more than 10 periods behind; so a run it did not say that of lasts between one period
    less and ~10 periods more than ``duration / rtf``. The band allows for the wall timer.
    """
    behind = _kept_up(run)
    assert behind is None, (
        f"real_time_factor {run.rtf:.4g} fell behind although the unpaced graph managed four "
        f"times it (and again at a quarter of it): {behind}")
    lo, hi = 0.9 * run.expected_wall, 1.5 * run.expected_wall
    assert lo <= run.plant_wall <= hi, (
        f"real_time_factor {run.rtf:.4g}: {run.duration} s simulated took {run.plant_wall:.3f} s wall, "
        f"expected {run.expected_wall:.3f} s (band {lo:.2f}..{hi:.2f} s)")
    # the launcher's total includes discovery and shutdown: never shorter than the paced part
    assert run.graph.wall_time >= lo, (run.graph.wall_time, lo)


def _samples_are_k_dt(run: PacedRun) -> None:
    assert "recorder: complete" in run.graph.recorder_report, run.graph.recorder_report
    n = int(round(run.duration / DT)) + 1
    assert run.periods == n - 1
    for key in LOOP_TOPICS:
        t = run.rec.topic(key).t_ns
        assert len(t) == n, f"{key}: {len(t)} samples, expected {n}"
        assert np.array_equal(t, np.arange(n) * DT_NS), f"{key}: stamps are not k * dt"
    for key in AHEAD_TOPICS:
        t = run.rec.topic(key).t_ns
        assert np.array_equal(t, np.arange(n + 1) * DT_NS), f"{key}: stamps are not k * dt"


def _settled(run: PacedRun) -> None:
    """No safe state, and over the last 30 % of the run the speed stays within 10 % of the
    reference (a mean alone would let a limit cycle around the reference pass)."""
    lim = run.rec.topic("protection_limits")
    if not np.all(lim.y >= 0.5):
        st = run.rec.topic("protection_status")
        words = [x["message"] for arr in st.status for x in arr if x["level"] == 2]
        raise AssertionError(f"the supervisor put the rig in safe state: {words[:1]}")
    shaft = run.rec.topic("shaft")
    late = shaft.velocity[shaft.t > 0.7 * run.duration]
    assert late.size
    worst = float(np.max(np.abs(late - SPEED)))
    assert worst <= 0.1 * SPEED, (f"speed not settled at {SPEED:g} rad/s: {late.min():.1f} .. "
                                  f"{late.max():.1f} rad/s over the last 30 % of the run")


def test_realtime_run_takes_duration_over_real_time_factor(rt1):
    _band(rt1)


def test_lockstep_run_is_complete(lockstep):
    _samples_are_k_dt(lockstep)


def test_a_factor_the_graph_cannot_keep_up_with_stretches_time_and_says_so(overloaded):
    behind = _kept_up(overloaded)
    assert behind is not None, (
        f"real_time_factor {overloaded.rtf:.3g}, eight times what the unpaced graph managed: "
        f"{overloaded.plant_wall:.3f} s wall for {overloaded.duration} s, and the plant did not say "
        f"it fell behind")
    assert overloaded.plant_wall > overloaded.expected_wall
    _samples_are_k_dt(overloaded)


def test_realtime_stamps_are_still_k_dt_and_nothing_is_lost(rt1):
    _samples_are_k_dt(rt1)


def test_doubling_real_time_factor_halves_the_wall_time(rt1, rt2):
    # wall seconds per simulated second scale as 1 / factor: 2 between rt1 and rt2 (or what
    # their factors say if one was repeated at a quarter); each run within its band first
    _band(rt1)
    _band(rt2)
    ratio = (rt2.plant_wall / rt2.duration) / (rt1.plant_wall / rt1.duration)
    want = rt1.rtf / rt2.rtf
    assert 0.75 * want <= ratio <= 1.33 * want, (
        f"wall time per simulated second at real_time_factor {rt2.rtf:.4g}: "
        f"{rt2.plant_wall / rt2.duration:.3f} s, at {rt1.rtf:.4g}: "
        f"{rt1.plant_wall / rt1.duration:.3f} s (ratio {ratio:.2f}, expected {want:.2f})")


def test_speed_approaches_reference_at_one_period_per_wall_tick(slow):
    _band(slow)
    _samples_are_k_dt(slow)
    _settled(slow)


def test_speed_approaches_reference_at_real_time_factor_1(rt1):
    # the plant steps one period per wall tick and serves its subscriptions in between,
    # so each period applies that period's latest command
    _settled(rt1)
