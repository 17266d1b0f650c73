"""Contract conformance as an outside party tests it: recordings NOT written by the rig.

The bags are written directly with ``rosbags`` and the CSVs with the ``csv`` module from an
independent DC-drive simulation (``tests/unit/test_contract_recordings.py``); they are fed to
``rig inspect``, ``rig diagnose ... --json`` and ``rig replay`` in their own processes. Each
works, or is refused with exit status 2 and one line naming the problem (never a traceback).
The diagnosis JSON is checked against the contract's keys and effect vocabulary
(shared/design/rig-contract.md, "Diagnosis output").
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit"))
from test_contract_recordings import (EFFECT_NAMES, FULL_COLUMNS, SIDECAR, SIDECAR_FULL,  # noqa: E402
                                      SIDECAR_PMSM, TS, contract_streams, custom_type_stream,
                                      description_stream, simulate_dc, simulate_pmsm, truncate, write_bag,
                                      write_csv)

from tests.rigcli import run_rig  # noqa: E402

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def sig():
    return simulate_dc(duration=1.0)


@pytest.fixture(scope="module")
def bags(sig, tmp_path_factory):
    """The foreign bags, written once for the module."""
    d = tmp_path_factory.mktemp("foreign")
    out = {"clean": write_bag(d / "clean", contract_streams(sig) + [description_stream({"machine": SIDECAR_FULL})]),
           "bench1": write_bag(d / "bench1", contract_streams(sig, ns="/bench1", clock=False, reference=False)
                               + [description_stream({**SIDECAR, "seed": 1}, ns="/bench1")]),
           "mixed": write_bag(d / "mixed", contract_streams(sig, every={"plant/shaft": 2, "load/torque_command": 10,
                                                                         "control/speed_reference": 10})
                              + [description_stream({"machine": SIDECAR})]),
           "nodesc": write_bag(d / "nodesc", contract_streams(sig))}
    ts, vendor = custom_type_stream(sig)
    out["vendor"] = write_bag(d / "vendor", contract_streams(sig) + [vendor, description_stream({"machine": SIDECAR})],
                              typestore=ts)
    out["truncated"] = truncate(out["clean"], d / "truncated", 0.6)
    JS = TS.types["sensor_msgs/msg/JointState"]
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)
    two = [s for s in contract_streams(sig) if s[0] != "/rig/plant/shaft"]
    two.append(("/rig/plant/shaft", JS.__msgtype__, [
        (int(t), JS(header=TS.types["std_msgs/msg/Header"](stamp=TS.types["builtin_interfaces/msg/Time"](
            sec=int(t // 10**9), nanosec=int(t % 10**9)), frame_id=""), name=["load_shaft", "motor_shaft"],
            position=np.array([0.0, sig["theta_m"][k]]), velocity=np.array([0.0, sig["omega_m"][k]]),
            effort=np.array([], dtype=np.float64))) for k, t in enumerate(t_ns)]))
    out["two_joints"] = write_bag(d / "two_joints", two + [description_stream({"machine": SIDECAR})])
    s = dict(sig, ia=sig["ia"].copy())
    s["ia"][[1000, 5000]] = np.nan
    out["nan_few"] = write_bag(d / "nan_few", contract_streams(s) + [description_stream({"machine": SIDECAR})])
    s["ia"][3000:3200] = np.nan
    out["nan_many"] = write_bag(d / "nan_many", contract_streams(s) + [description_stream({"machine": SIDECAR})])
    return out


def _ok_or_refused(rc: int, log: str, refused: int = 2) -> None:
    assert "Traceback" not in log, log
    assert rc in (0, refused), f"exit {rc}:\n{log}"
    if rc == refused:
        lines = [x for x in log.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("rig: error: "), log


def _check_contract_json(d: dict) -> None:
    """shared/design/rig-contract.md, "Diagnosis output"."""
    assert d["machine"] in ("dc", "pmsm", "induction")
    assert isinstance(d["effects"], list)
    for e in d["effects"]:
        assert e["name"] in EFFECT_NAMES, e["name"]
        assert isinstance(e["parameters"], dict) and isinstance(e["evidence"], str) and e["evidence"]
        assert isinstance(e["improvement"], (int, float))
    fit = d["fit"]
    assert fit["held_out"] is True
    for part in ("before", "after"):
        assert fit[part], part
        for signal, row in fit[part].items():
            assert isinstance(row["rms"], (int, float)) and isinstance(row["nrmse"], (int, float)), (part, signal)


# -- rig inspect ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["clean", "bench1", "mixed", "nodesc", "vendor", "truncated", "two_joints"])
def test_rig_inspect_foreign_bag(bags, name, tmp_path):
    rc, log = run_rig(["inspect", str(bags[name])], tmp_path / "log.txt")
    assert rc == 0 and "Traceback" not in log, log
    assert "plant/phase_currents" in log and "geometry_msgs/msg/Vector3Stamped" in log
    if name == "truncated":
        assert "truncated" in log
    if name == "nodesc":
        assert "no description" in log
    else:
        assert "R=2" in log, log


def test_rig_inspect_into_a_closed_pipe_exits_quietly(bags, tmp_path):
    """``rig inspect BAG | head``: the reader has gone (read end closed before the first
    write, so every write fails with EPIPE); no BrokenPipeError traceback, exit 141 like a
    process ended by SIGPIPE."""
    import os
    import subprocess

    from drive_rig import procs

    from tests.rigcli import HANG_S, RIG

    r, w = os.pipe()
    os.close(r)
    did = procs.free_domain_id()
    try:
        p = subprocess.run([str(RIG), "inspect", str(bags["clean"])], stdout=w, stderr=subprocess.PIPE,
                           env=procs.clean_env(did), timeout=HANG_S, text=True)
    finally:
        os.close(w)
        procs.release_domain_id(did)
    assert "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr
    assert p.returncode == 141, p.stderr


def test_rig_inspect_csv_and_its_refusals(sig, tmp_path):
    path = write_csv(tmp_path / "run.csv", sig, FULL_COLUMNS, SIDECAR_FULL)
    rc, log = run_rig(["inspect", str(path)], tmp_path / "log.txt")
    assert rc == 0 and "omega_m" in log and "[N m]" in log, log
    bad = write_csv(tmp_path / "bad.csv", sig, FULL_COLUMNS,
                    {"machine": "dc", "parameters": {**SIDECAR["parameters"], "R": "2 ohm"}})
    rc, log = run_rig(["inspect", str(bad)], tmp_path / "log2.txt")
    _ok_or_refused(rc, log)
    assert rc == 2 and "parameters.R" in log


# -- rig diagnose --------------------------------------------------------------------------------

NOT_ANALYSED = 3    # rig diagnose's exit status for a recording it could not analyse


def _diagnose(rec: Path, tmp_path: Path, *extra: str) -> tuple[int, str, dict | None]:
    """``rig diagnose``: (exit status, log, JSON). A refusal is exit 3 with one error line and
    a JSON of status not_analysed that gives the reason and has no effects list."""
    out = tmp_path / "d.json"
    if out.exists():
        out.unlink()
    rc, log = run_rig(["diagnose", str(rec), "--json", str(out), *extra], tmp_path / "diag.txt")
    _ok_or_refused(rc, log, refused=NOT_ANALYSED)
    d = json.loads(out.read_text())
    if rc == 0:
        assert d["status"] == "analysed", d
    else:
        assert d["status"] == "not_analysed" and d["reason"] and "effects" not in d, d
        assert d["reason"] in log, (d["reason"], log)
    return rc, log, d


@pytest.mark.slow
@pytest.mark.parametrize("name", ["clean", "bench1", "mixed", "two_joints", "nan_few", "vendor"])
def test_diagnose_clean_foreign_bag_finds_nothing_missing(bags, name, tmp_path):
    rc, log, d = _diagnose(bags[name], tmp_path)
    assert rc == 0, log
    _check_contract_json(d)
    assert d["machine"] == "dc"
    assert d["effects"] == [], log
    assert set(d["fit"]["before"]) >= {"ia", "omega_m"}


@pytest.mark.slow
@pytest.mark.parametrize("columns", [FULL_COLUMNS, ("t", "omega_m", "ia", "theta_m", "torque_load_cmd"),
                                     ("t", "ia", "va", "omega_m", "torque_load_cmd")],
                         ids=["all", "reordered_no_voltage", "applied_voltage_speed_only"])
def test_diagnose_clean_foreign_csv_finds_nothing_missing(sig, columns, tmp_path):
    path = write_csv(tmp_path / "run.csv", sig, columns)
    rc, log, d = _diagnose(path, tmp_path)
    assert rc == 0, log
    _check_contract_json(d)
    assert d["effects"] == [], log


@pytest.mark.slow
def test_diagnose_names_a_hidden_inertia_error_in_the_contract_vocabulary(tmp_path):
    """The truth has 30 % more inertia than the sidecar says (ten speed steps, so that the
    held-out blocks hold accelerations too)."""
    sig = simulate_dc(duration=1.0, params={"J": 1.3 * SIDECAR["parameters"]["J"]}, n_steps=10)
    path = write_csv(tmp_path / "j.csv", sig, FULL_COLUMNS)
    rc, log, d = _diagnose(path, tmp_path)
    assert rc == 0, log
    _check_contract_json(d)
    assert [e["name"] for e in d["effects"]] == ["inertia_error"], log
    assert d["effects"][0]["parameters"]["J"] == pytest.approx(1.3 * SIDECAR["parameters"]["J"], rel=0.05)
    assert d["fit"]["before"]["omega_m"]["rms"] > 2 * d["fit"]["after"]["omega_m"]["rms"]


@pytest.mark.slow
def test_diagnose_refusals_name_the_problem(sig, bags, tmp_path):
    rc, log, _ = _diagnose(bags["nodesc"], tmp_path)
    assert rc == NOT_ANALYSED and "--model" in log
    side = tmp_path / "machine.yaml"
    side.write_text(yaml.safe_dump(SIDECAR))
    rc, log, d = _diagnose(bags["nodesc"], tmp_path, "--model", str(side))
    assert rc == 0 and d["effects"] == [], log
    rc, log, _ = _diagnose(bags["nan_many"], tmp_path)
    assert rc == NOT_ANALYSED and "NaN" in log and "ia" in log
    path = write_csv(tmp_path / "noi.csv", sig, ("t", "omega_m", "va_ref"))
    rc, log, _ = _diagnose(path, tmp_path)
    assert rc == NOT_ANALYSED and "missing signal" in log and "ia" in log
    rc, log, _ = _diagnose(bags["truncated"], tmp_path)          # 0.6 s salvaged: diagnosed
    assert rc == 0, log


@pytest.mark.slow
def test_diagnose_accepts_a_slow_temperature_sensor(sig, tmp_path):
    """An optional winding temperature (sensor_msgs/Temperature) at 10 Hz beside 10 kHz
    currents: a slow signal, interpolated onto the current grid with a note, not refused."""
    Temp = TS.types["sensor_msgs/msg/Temperature"]
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)[::1000]
    hdr = TS.types["std_msgs/msg/Header"]
    tm = TS.types["builtin_interfaces/msg/Time"]
    temp = ("/rig/plant/temperature/stator", Temp.__msgtype__,
            [(int(t), Temp(header=hdr(stamp=tm(sec=int(t // 10**9), nanosec=int(t % 10**9)), frame_id=""),
                           temperature=40.0, variance=0.0)) for t in t_ns])
    bag = write_bag(tmp_path / "b", contract_streams(sig) + [temp, description_stream({"machine": SIDECAR})])
    rc, log, d = _diagnose(bag, tmp_path)
    assert rc == 0, log
    assert d["effects"] == [], log
    assert any("temp_stator: a slow signal (11 sample(s)" in n for n in d["notes"]), d["notes"]


@pytest.mark.slow
def test_diagnose_without_the_load_command_does_not_invent_physics(sig, tmp_path):
    """A 0.4 N m load applied, its torque_load_cmd column absent: refused, naming the column
    and why (a load left out would be named as missing physics), not diagnosed as zero load."""
    path = write_csv(tmp_path / "noload.csv", sig, ("t", "ia", "va_ref", "theta_m", "omega_m"))
    rc, log, d = _diagnose(path, tmp_path)
    assert rc == NOT_ANALYSED, d
    assert "missing signal: load-torque command torque_load_cmd" in log and "mechanical equation" in log, log


PMSM_COLUMNS = ("t", "ia", "ib", "ic", "va_ref", "vb_ref", "vc_ref", "theta_m", "omega_m", "torque_load_cmd",
                "omega_ref")


@pytest.fixture(scope="module")
def pmsm_sig():
    return simulate_pmsm(duration=1.0)


@pytest.mark.slow
def test_diagnose_clean_foreign_pmsm_bag_with_its_model_finds_nothing_missing(pmsm_sig, tmp_path):
    """The contract's example PMSM (three phases on x, y, z), ideal: with a model file saying
    so (no iron loss in its extras) nothing is missing."""
    bag = write_bag(tmp_path / "pmsm", contract_streams(pmsm_sig) + [description_stream({"machine": SIDECAR_PMSM})])
    model = tmp_path / "pmsm.yaml"
    model.write_text(yaml.safe_dump(SIDECAR_PMSM))
    (tmp_path / "pmsm.extras.yaml").write_text(yaml.safe_dump({"thermal": {"k_h": 0.0, "k_e": 0.0}}))
    rc, log, d = _diagnose(bag, tmp_path, "--model", str(model))
    assert rc == 0, log
    _check_contract_json(d)
    assert d["machine"] == "pmsm" and d["effects"] == [], log
    assert {"id", "iq", "omega_m"} <= set(d["fit"]["before"])


@pytest.mark.slow
def test_diagnose_clean_foreign_pmsm_csv_with_the_contract_sidecar_finds_nothing_missing(pmsm_sig, tmp_path):
    """The contract's sidecar names an ideal PMSM: the nominal model is that machine, without
    the rig's Grcar PMAC iron-loss drag (which an ideal PMSM was diagnosed against as
    coulomb_friction T_c = -0.060 N m), so nothing is missing; a bag whose description is the
    sidecar likewise, without a model file."""
    path = write_csv(tmp_path / "pmsm.csv", pmsm_sig, PMSM_COLUMNS, SIDECAR_PMSM)
    rc, log, d = _diagnose(path, tmp_path)
    assert rc == 0, log
    _check_contract_json(d)
    assert d["effects"] == [], log
    assert any("no flux harmonics, cogging or iron loss" in n for n in d["notes"]), d["notes"]
    bag = write_bag(tmp_path / "pmsm", contract_streams(pmsm_sig) + [description_stream({"machine": SIDECAR_PMSM})])
    rc, log, d = _diagnose(bag, tmp_path)
    assert rc == 0 and d["effects"] == [], log


# -- rig replay ----------------------------------------------------------------------------------

def test_replay_a_foreign_bag_under_another_namespace_with_its_own_machine(bags, sig, tmp_path):
    """/bench1 namespace, no /clock, description = the sidecar itself (no recorded nodes):
    the observer runs on the described machine and recovers the applied 0.4 N m."""
    from drive_rig.bagio import read_bag

    out = tmp_path / "replayed"
    rc, log = run_rig(["replay", str(bags["bench1"]), "--run", "load_torque_observer", "-o", str(out)],
                      tmp_path / "replay.txt")
    assert rc == 0 and "Traceback" not in log, log
    assert "recorder: complete" in log, log
    rec = read_bag(out)
    n = len(sig["t"])
    assert len(rec.topic("phase_currents")) == n and len(rec.topic("shaft")) == n
    est = rec.topic("load_torque_estimate")
    assert len(est) == n, log
    loaded = (est.t > 0.6) & (est.t < 0.8)
    assert np.mean(est.torque_z[loaded]) == pytest.approx(0.4, abs=0.01)
    assert abs(np.mean(est.torque_z[(est.t > 0.2) & (est.t < 0.3)])) < 0.01


def test_replay_refuses_a_foreign_bag_without_machine(bags, tmp_path):
    rc, log = run_rig(["replay", str(bags["nodesc"]), "--run", "load_torque_observer"],
                      tmp_path / "replay.txt")
    _ok_or_refused(rc, log)
    assert rc == 2 and "names no machine" in log, log


def test_replay_republishes_a_foreign_namespace_under_the_rigs(bags, sig, tmp_path):
    """``rig replay BAG -o OUT`` of a /bench1 bag: every contract topic it has arrives under /rig."""
    from drive_rig.bagio import read_bag

    out = tmp_path / "again"
    rc, log = run_rig(["replay", str(bags["bench1"]), "-o", str(out)], tmp_path / "replay.txt")
    assert rc == 0 and "Traceback" not in log, log
    rec = read_bag(out)
    assert rec.namespace == "/rig"
    for key, col in (("phase_currents", "ia"), ("phase_voltages", "va"), ("voltage_command", "va_ref"),
                     ("shaft", "omega_m"), ("load_torque_command", "torque_load_cmd")):
        assert f"/rig/{rec.topic(key).name.split('/rig/')[1]}" == rec.topic(key).name, key
        assert np.array_equal(rec.column(col)[1], sig[col]), key


# -- recordings as real drives write them (issue 11) -------------------------------------------

MECH_SIDECAR = {"machine": "dc", "parameters": {k: SIDECAR["parameters"][k] for k in ("Kt", "J", "B")},
                "rated": {"T": 2.0, "P": 60.0, "IP": "54"}}


@pytest.mark.slow
def test_a_current_controlled_drives_recording_with_a_mechanical_sidecar(tmp_path):
    """No R, L, Ke in the sidecar, nameplate keys the tool does not know, no voltages: the
    mechanical path alone finds the truth's 30 % more inertia."""
    sig = simulate_dc(duration=1.0, params={"J": 1.3 * SIDECAR["parameters"]["J"]}, n_steps=10)
    path = write_csv(tmp_path / "cc.csv", sig, ("t", "ia", "theta_m", "omega_m", "torque_load_cmd"),
                     MECH_SIDECAR)
    rc, log, d = _diagnose(path, tmp_path)
    assert rc == 0, log
    assert d["recording"]["voltages"] == "none" and d["path"] == "mechanical only", d["recording"]
    assert [e["name"] for e in d["effects"]] == ["inertia_error"], log
    assert d["effects"][0]["parameters"]["J"] == pytest.approx(1.3 * SIDECAR["parameters"]["J"], rel=0.05)
    model = yaml.safe_load((tmp_path / "d.model.yaml").read_text())
    assert "R" not in model["parameters"] and model["rated"]["IP"] == "54"


@pytest.mark.slow
def test_a_host_polled_recording_is_resampled_and_diagnosed(tmp_path):
    """The DC drive logged by a host at ~2 kHz with 15 % jitter and every 9th poll dropped:
    resampled (said in ``recording``), gaps left out, and nothing missing found."""
    sig = simulate_dc(duration=1.0)
    rng = np.random.default_rng(4)
    t_poll = np.cumsum(5e-4 * (1 + 0.15 * rng.uniform(-1, 1, 2100)))
    t_poll = t_poll[(t_poll < sig["t"][-1]) & (np.arange(len(t_poll)) % 9 != 0)]
    polled = {"t": t_poll}
    for c in FULL_COLUMNS[1:]:
        polled[c] = np.interp(t_poll, sig["t"], sig[c])
    path = write_csv(tmp_path / "poll.csv", polled, ("t", "ia", "theta_m", "omega_m", "torque_load_cmd"))
    rc, log, d = _diagnose(path, tmp_path)
    assert rc == 0, log
    rec = d["recording"]
    assert rec["resampled_to"] == pytest.approx(np.median(np.diff(t_poll)), rel=1e-6), rec
    assert rec["gaps"] >= 150 and rec["segments"] >= 150, rec
    assert d["effects"] == [], log
