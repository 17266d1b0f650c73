"""Lockstep IRFOC controller stage (drive_control.irfoc_stage): contract, protection, estimator.

The plant is a compact exact induction-machine model in this file (stationary-frame T circuit
with flux linkages as states, RK4, Karnopp friction; copied from tests/unit/test_irfoc.py), so
the stage is tested without drive_plant's stage. The loop follows docs/architecture.md:
measurements at t_k -> controller -> voltage held over [t_k, t_k+1); the protection limits
given to step k are those of t_{k-1}.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_control.irfoc_stage import IRFOCStage
from drive_core.errors import ParameterError
from drive_core.machines import load_machine
from tests.exact_im import ExactIM

SPEC = load_machine("aeg_eam90sy4")
P = SPEC.parameters
DT = 2e-4
DT_NS = 200_000
RPM = math.pi / 30.0
W_REF = 1000.0 * RPM
T_HALF = 0.5 * SPEC.rated.T


def ramp(t0=0.05, t_ramp=0.25):
    return lambda t: 0.0 if t < t0 else min(1.0, (t - t0) / t_ramp) * W_REF


def make(**cfg):
    cfg.setdefault("dt", DT)
    cfg.setdefault("i_max", 6.0)
    return IRFOCStage(cfg)


def run(stage, T_end, wref, load=lambda t: 0.0, limits=None, shaft=None, record=None):
    """Closed loop of the stage with the exact machine; returns arrays of the outputs.

    ``limits(t)`` -> (i_q limit, enable) published at t (consumed one period later);
    ``shaft(k, w)`` -> the shaft message's velocity (None: the message is lost).
    """
    plant = ExactIM(P, n_sub=2)
    rows = []
    prev_limits = None
    for k in range(int(round(T_end / DT))):
        t_ns = k * DT_NS
        t = t_ns * 1e-9
        ia, ib, ic = plant.phase_currents()
        inputs = {"phase_currents": {"x": ia, "y": ib, "z": ic},
                  "speed_reference": {"position": None, "velocity": wref(t), "effort": None}}
        v = plant.w if shaft is None else shaft(k, plant.w)
        if v is not None or shaft is None:
            inputs["shaft"] = {"position": 0.0, "velocity": v, "effort": None}
        if prev_limits is not None and "protection_limits" in [i.key for i in stage.inputs_used()]:
            inputs["protection_limits"] = prev_limits
        out = stage.step(k, t_ns, inputs)
        if record is not None:
            record.append(out)
        vc, cr = out["voltage_command"], out["current_reference"]
        rows.append((t, plant.w, vc["x"], vc["y"], vc["z"], cr["x"], cr["y"], cr["z"]))
        if limits is not None:
            lq, en = limits(t)
            prev_limits = {"x": lq, "y": en, "z": 0.0}
        # the plant applies the phase references (no zero sequence): alpha-beta from them
        va, vb, vc_ = vc["x"], vc["y"], vc["z"]
        en_now = 1.0 if stage.enabled else 0.0
        plant.step(DT, en_now * (2 * va - vb - vc_) / 3.0, en_now * (vb - vc_) / math.sqrt(3.0), load(t))
    a = np.array(rows)
    names = ("t", "w", "va", "vb", "vc", "id_ref", "iq_ref", "w_est")
    return {n: a[:, j] for j, n in enumerate(names)}, plant


@pytest.fixture(scope="module")
def loaded():
    """0 -> 1000 r/min ramp, half rated load from 0.5 s, 1.6 s."""
    stage = make(estimator_period=0.01)
    r, plant = run(stage, 1.6, ramp(), load=lambda t: T_HALF if t >= 0.5 else 0.0)
    return r, stage, plant


def test_contract_flat_values_and_stamps():
    stage = make()
    assert stage.name == "controller" and not stage.leading and not stage.master
    assert stage.OUTPUTS == ("voltage_command", "current_reference", "load_torque_estimate",
                             "rfoc_currents", "im_parameter_estimate")
    keys = {i.key: i.lag for i in stage.inputs_used()}
    assert keys == {"phase_currents": 0, "shaft": 0, "speed_reference": 0, "protection_limits": 1}
    # k = 0: the lagged limits are not waited for; from k = 1 they are
    avail = {"phase_currents": 1, "shaft": 1, "speed_reference": 1}
    assert stage.missing(0, avail) == [] and stage.missing(1, avail) == ["protection_limits"]
    assert "protection_limits" not in [i.key for i in make(use_protection=False).inputs_used()]
    rec = []
    r, _ = run(stage, 0.1, ramp(t0=0.0), record=rec)
    for out in rec:
        assert set(out) == set(stage.OUTPUTS)
        assert set(out["load_torque_estimate"]) == {"torque_z", "force_z"}
        for key in ("voltage_command", "current_reference", "rfoc_currents", "im_parameter_estimate"):
            v = out[key]
            assert set(v) == {"x", "y", "z"} and all(type(x) is float for x in v.values())
        assert out["load_torque_estimate"]["force_z"] == out["current_reference"]["z"]
    # a balanced command: va* + vb* + vc* = 0
    assert np.max(np.abs(r["va"] + r["vb"] + r["vc"])) < 1e-9
    assert np.max(np.abs(r["va"])) > 10.0
    # reactive stage: the output of step k is the controller's output for the measurement at t_k
    stage.step(7, 7 * DT_NS, {"phase_currents": {"x": 0.0, "y": 0.0, "z": 0.0},
                              "speed_reference": {"velocity": 0.0}, "shaft": None})
    assert stage.last_output.t == pytest.approx(7 * DT, abs=1e-15)
    d = stage.describe()
    assert d["parameters"]["machine"] == "aeg_eam90sy4" and d["parameters"]["estimator"] == "global"
    assert set(d["estimator_outputs"]["quantities"]) == {"Rs", "Rr", "Lr", "T_stator", "T_rotor"}
    assert d["estimator_outputs"]["initial"]["Rs"] == P.Rs
    assert d["estimator"]["mode"] == "global" and d["gains"]["i_max"] == 6.0


def test_closed_loop_sensorless_tracking(loaded):
    r, stage, plant = loaded
    m = r["t"] >= 1.3
    err = np.max(np.abs(r["w"][m] - W_REF)) / RPM
    est = np.max(np.abs(r["w_est"][m] - r["w"][m])) / RPM
    print(f"\nstage closed loop, 1000 r/min, {T_HALF} N m: |w - w*| <= {err:.3f} r/min, "
          f"|w_est - w| <= {est:.3f} r/min, Rr = {stage.estimate.Rr:.4f} ohm, "
          f"Lr = {stage.estimate.Lr:.5f} H, T = {stage.estimate.T_stator:.4f} degC")
    assert err < 3.0 and est < 3.0          # r/min (the deep bar is not in this plant)
    assert np.all(np.abs(r["id_ref"]) <= 6.0) and np.max(r["id_ref"]) > 2.0
    # the estimator's updates reach the simulated motor
    m_ = stage.core.motor
    assert (m_.Rs, m_.Rr, m_.Lr) == (stage.estimate.Rs, stage.estimate.Rr, stage.estimate.Lr)
    assert stage.estimate.Rr > P.Rr and stage.estimate.Lr < P.Lr      # deep bar at the slip
    assert stage.estimate.T_stator > 20.0                               # heating has begun


def test_respects_the_current_vector_limit_from_protection():
    free, _ = run(make(), 0.4, lambda t: W_REF, limits=lambda t: (100.0, 1.0))
    lim, _ = run(make(), 0.4, lambda t: W_REF, limits=lambda t: (3.0, 1.0))
    # the supervisor limits |i_s| (what its meter integrates): i_q* gets sqrt(3^2 - i_d*^2);
    # k = 0 uses the nominal limit (no limits yet), every later step the 3 A of t_{k-1}
    cap = np.sqrt(np.maximum(9.0 - lim["id_ref"][1:] ** 2, 0.0))
    assert np.all(np.abs(lim["iq_ref"][1:]) <= cap + 1e-9)
    assert np.max(np.abs(lim["iq_ref"][1:]) / np.maximum(cap, 1e-9)) == pytest.approx(1.0)  # active
    assert np.max(free["iq_ref"]) > 3.0
    k = int(round(0.15 / DT))
    print(f"\n|i_s| limit 3 A: {lim['w'][k] / RPM:.0f} r/min at 0.15 s, {free['w'][k] / RPM:.0f} r/min without")
    assert lim["w"][k] < 0.7 * free["w"][k]          # less torque, slower acceleration


def test_resets_on_enable_zero():
    stage = make()
    en = lambda t: (100.0, 0.0 if 0.3 <= t < 0.35 else 1.0)
    r, _ = run(stage, 0.45, ramp(t0=0.0, t_ramp=0.2), limits=en)
    t = r["t"]
    before = (t > 0.25) & (t < 0.3)
    off = (t > 0.3 + 1.5 * DT) & (t < 0.35)          # lag 1: the step after t = 0.3
    assert np.min(r["w_est"][before]) > 50.0
    for key in ("va", "vb", "vc", "id_ref", "iq_ref", "w_est"):
        assert np.all(r[key][off] == 0.0)
    assert stage.enabled
    # re-enabled: the controller restarted from rest (simulated motor unmagnetised, at 0)
    back = np.argmax(t > 0.35 + 1.5 * DT)
    assert r["w_est"][back] < 1.0 and r["id_ref"][back] > 0.0
    assert stage.estimate.T_stator >= 20.0          # the estimates survive the reset


def test_shaft_input_changes_nothing():
    rng = np.random.default_rng(1)
    junk = rng.uniform(-1e3, 1e3, 5000)

    def corrupt(k, w):
        return [math.nan, None, math.inf, float(junk[k])][k % 4]

    rec_a, rec_b = [], []
    run(make(), 0.3, ramp(t0=0.0, t_ramp=0.2), record=rec_a, limits=lambda t: (2.0, 1.0))
    run(make(), 0.3, ramp(t0=0.0, t_ramp=0.2), record=rec_b, limits=lambda t: (2.0, 1.0), shaft=corrupt)
    assert rec_a == rec_b                           # bit-identical outputs


def test_estimator_none_keeps_nominal_parameters():
    stage = make(estimator="none")
    run(stage, 0.3, ramp(t0=0.0, t_ramp=0.2), load=lambda t: T_HALF)
    m = stage.core.motor
    assert (m.Rs, m.Rr, m.Lr) == (P.Rs, P.Rr, P.Lr)
    assert stage.describe()["estimator"]["mode"] == "none"


def test_non_finite_current_is_a_fault_and_bad_parameters_are_refused():
    stage = make()
    out = stage.step(0, 0, {"phase_currents": {"x": math.nan, "y": 0.0, "z": 0.0},
                            "speed_reference": {"velocity": 0.0}, "shaft": None})
    assert all(math.isnan(v) for v in out["voltage_command"].values())
    assert stage.faults and "i_a" in stage.faults[0]
    with pytest.raises(ParameterError, match="estimator"):
        make(estimator="kalman")
    with pytest.raises(ParameterError, match="gains"):
        make(gains="[1, 2]")
    with pytest.raises(ParameterError, match="gains"):
        make(gains='{"no_such_gain": 1}')
    with pytest.raises(ParameterError, match="induction"):
        make(machine="festo_emms_as_70")
    with pytest.raises(ParameterError, match="estimator_period"):
        make(estimator_period=0.0)


def test_mras_speed_source_lag1_and_d_axis_prbs():
    """speed_source = mras: the speed PI's feedback is the MRAS speed of t_{k-1} (0 at k = 0),
    a lost estimate is a fault; prbs_amplitude adds +-A to i_d*, reproducible from the seed."""
    from drive_control.irfoc_stage import PRBS

    stage = make(speed_source="mras", use_protection=False, estimator="none")
    assert {i.key: i.lag for i in stage.inputs_used()}["mras_estimate"] == 1
    assert "mras_estimate" not in [i.key for i in make().inputs_used()]
    cur = {"x": 0.0, "y": 0.0, "z": 0.0}
    ref = {"velocity": 50.0}
    stage.step(0, 0, {"phase_currents": cur, "speed_reference": ref, "shaft": None})
    assert stage.last_output.i_q_ref > 0.0          # k = 0: the MRAS's initial 0 rad/s
    # the feedback is the estimate: at 50 rad/s (the reference) the speed PI gets no error,
    # so i_q* stays at its integral; at 80 rad/s it is driven negative
    a = make(speed_source="mras", use_protection=False, estimator="none")
    b = make(speed_source="mras", use_protection=False, estimator="none")
    out_a = a.step(1, DT_NS, {"phase_currents": cur, "speed_reference": ref,
                              "mras_estimate": {"x": 50.0, "y": 0.0, "z": 0.0}})
    out_b = b.step(1, DT_NS, {"phase_currents": cur, "speed_reference": ref,
                              "mras_estimate": {"x": 80.0, "y": 0.0, "z": 0.0}})
    assert out_a["current_reference"]["y"] == pytest.approx(0.0, abs=1e-12)
    assert out_b["current_reference"]["y"] < 0.0
    out = a.step(2, 2 * DT_NS, {"phase_currents": cur, "speed_reference": ref})
    assert math.isnan(out["voltage_command"]["x"]) and "mras_estimate" in a.faults[-1]
    # the PRBS: +-A, constant over a switching period, the same sequence from the same seed
    s1, s2 = PRBS(0.5, 0.01, 3), PRBS(0.5, 0.01, 3)
    v = [s1.value(k * 1e-3) for k in range(400)]
    assert set(v) == {0.5, -0.5} and v == [s2.value(k * 1e-3) for k in range(400)]
    assert all(len(set(v[10 * n:10 * n + 10])) == 1 for n in range(40))
    plain = make(estimator="none", use_protection=False)
    exc = make(estimator="none", use_protection=False, prbs_amplitude=0.5, prbs_period=0.01, prbs_seed=3)
    for k in range(3):
        o0 = plain.step(k, k * DT_NS, {"phase_currents": cur, "speed_reference": ref})
        o1 = exc.step(k, k * DT_NS, {"phase_currents": cur, "speed_reference": ref})
        assert o1["current_reference"]["x"] - o0["current_reference"]["x"] == pytest.approx(s1.value(k * DT))
    with pytest.raises(ParameterError, match="speed_source"):
        make(speed_source="encoder")
    with pytest.raises(ParameterError, match="prbs_period"):
        make(prbs_amplitude=0.5, prbs_period=0.0)
