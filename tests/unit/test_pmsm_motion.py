"""Seed 001 §9.4 motion control on the PMSM (issue 6): the machine-agnostic motion cores over
the FOC's current loop, the PMSM plant's flywheel schedule, and the DOB on the instantaneous
speed observer's speed; findings of the named scenarios read back from their bags."""

from __future__ import annotations

import json
import math

import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.experiment import run_composed


def _findings(tmp_path, name, **params):
    sc = scenarios.make(name, **params)
    bag = tmp_path / f"{name}-{len(list(tmp_path.iterdir()))}"
    run_composed(sc, bag)
    return analyse(sc, bag)["metrics"]


# -- cores -----------------------------------------------------------------------------------

def test_motion_model_of_the_dc_machine_and_the_pmsm():
    from drive_control.robust_motion import MotionModel

    dc = load_machine("festo_emms_as_70")
    pm = load_machine("grcar_pmac")
    assert MotionModel.of(dc) == MotionModel(dc.parameters.J, dc.parameters.Kt, dc.parameters.B)
    m = MotionModel.of(pm)
    assert m.K_tn == pytest.approx(1.5 * pm.parameters.p * pm.parameters.psi_pm)
    assert (m.J_n, m.B_n) == (pm.parameters.J, pm.parameters.B)
    with pytest.raises(ParameterError, match="dc or pmsm"):
        MotionModel.of(load_machine("aeg_eam90sy4"))
    with pytest.raises(ParameterError, match="J_n"):
        MotionModel(0.0, 1.0)


def test_speed_pi_design_is_the_cascades_pole_placement():
    import dataclasses

    from drive_control.dc_cascade import CascadeGains
    from drive_control.robust_motion import speed_pi_design

    p = load_machine("festo_emms_as_70").parameters
    for J in (p.J, 3.0 * p.J):
        g = CascadeGains.design(dataclasses.replace(p, J=J), omega_s=2 * math.pi * 10)
        assert speed_pi_design(J, p.B, p.Kt, 2 * math.pi * 10) == (g.Kp_w, g.Ki_w, g.b_w)
    with pytest.raises(ParameterError, match="damping"):
        speed_pi_design(p.J, p.B, p.Kt, 0.1 * p.B / (2 * p.J))


def test_pmsm_cores_need_the_foc_as_inner_loop():
    from drive_control.robust_motion import RobustAccelerationController, SelfTuningSpeedController

    pm = load_machine("grcar_pmac")
    dob = RobustAccelerationController(pm, 1e-4, K_v=120.0, g=200.0)
    assert dob.current is None
    with pytest.raises(ParameterError, match="current loop"):
        dob.step_values(10.0, 0.0, 0.0, 10.0, 300.0)
    # J_n/k_t a* + T_dis/k_t: at rest with no disturbance, the P acceleration reference alone
    assert dob.current_reference(10.0, 0.0, 0.0, 100.0) == pytest.approx(pm.parameters.J * 1200.0 / dob.model.K_tn)
    assert dob.current_reference(1e3, 0.0, 0.0, 5.0) == 5.0
    with pytest.raises(InputError, match="i_max"):
        dob.current_reference(0.0, 0.0, 0.0, -1.0)
    with pytest.raises(InputError, match="y"):
        dob.current_reference(0.0, math.nan, 0.0, 1.0)
    st = SelfTuningSpeedController(pm, 1e-4, omega_c=3000.0, angle_resolution=2 * math.pi / 4096)
    with pytest.raises(ParameterError, match="current loop"):
        st.step_values(0.0, 0.0, 0.0, 1.0, 300.0)
    with pytest.raises(ParameterError, match="omega_c"):
        SelfTuningSpeedController(pm, 1e-4, omega_s=2000.0, omega_c=3000.0)
    with pytest.raises(ParameterError, match="speed_source"):
        RobustAccelerationController(pm, 1e-4, speed_source="tacho")


def test_robust_motion_stage_on_the_pmsm_drives_the_foc_in_torque_mode():
    from drive_control.robust_motion_stage import RobustMotionStage

    st = RobustMotionStage({"machine": "grcar_pmac", "dt": 1e-4, "settings": json.dumps({"K_v": 120.0, "g": 200.0})})
    assert st.OUTPUTS == ("voltage_command", "current_reference", "disturbance_estimate")
    out = st.step(0, 0, {"phase_currents": {"x": 0.0, "y": 0.0, "z": 0.0},
                         "shaft": {"position": 0.0, "velocity": 0.0, "effort": None},
                         "speed_reference": {"velocity": 10.0}})
    i_q_ref = out["current_reference"]["y"]
    assert i_q_ref == pytest.approx(st.core.model.J_n * 1200.0 / st.core.model.K_tn)
    assert out["current_reference"]["z"] == pytest.approx(st.foc.kt * i_q_ref)   # torque reference
    v = out["voltage_command"]         # theta_e = 0: u_q > 0 on the beta axis, none on phase a
    assert v["x"] == pytest.approx(0.0, abs=1e-9) and v["y"] > 0.0 > v["z"]
    obs = RobustMotionStage({"machine": "grcar_pmac", "settings": json.dumps({"speed_source": "observer"})})
    assert obs.OUTPUTS[-1] == "speed_estimate" and obs.uses_angle
    with pytest.raises(ParameterError, match="only for a pmsm"):
        RobustMotionStage({"foc_gains": json.dumps({"current_bw": 2000.0})})
    with pytest.raises(ParameterError, match="dc or pmsm"):
        RobustMotionStage({"machine": "aeg_eam90sy4"})
    lost = st.step(1, 100000, {"phase_currents": {"x": 0.0, "y": 0.0, "z": 0.0}, "shaft": None,
                               "speed_reference": {"velocity": 10.0}})
    assert math.isnan(lost["voltage_command"]["x"]) and st.faults


# -- the PMSM plant's flywheel -----------------------------------------------------------------

def _pmsm_accelerate(profile=None, coupling="speed", n=300, T_drive=2.0):
    """The load machine drives the shaft (gates blocked: no motor torque) with ``T_drive`` N m."""
    from drive_core.pmsm_params import PMSMExtras
    from drive_plant.pmsm_plant import PMSMDrivePlant

    spec = load_machine("grcar_pmac")
    plant = PMSMDrivePlant(spec, 1e-4, extras=PMSMExtras(), J_extra_profile=profile, J_extra_coupling=coupling)
    for _ in range(n):
        plant.step((0.0, 0.0, 0.0), -T_drive, enable=False)
    return plant


def test_pmsm_plant_flywheel_schedule():
    J = load_machine("grcar_pmac").parameters.J
    free = _pmsm_accelerate()
    zero = _pmsm_accelerate(json.dumps({"kind": "constant", "value": 0.0}))
    assert zero.motor.state == free.motor.state and zero.truth().J == free.truth().J == J
    heavy = _pmsm_accelerate(json.dumps({"kind": "constant", "value": 2.0 * J}))
    assert heavy.truth().J == pytest.approx(3.0 * J)
    # the same torque accelerates three times the inertia about three times slower
    assert heavy.motor.omega_m / free.motor.omega_m == pytest.approx(1 / 3, rel=0.1)
    step = json.dumps({"kind": "step", "t0": 0.02, "before": 0.0, "after": 2.0 * J})
    w_before = _pmsm_accelerate(step, n=200).motor.omega_m
    mom = _pmsm_accelerate(step, "momentum", n=201).motor.omega_m
    spd = _pmsm_accelerate(step, "speed", n=201).motor.omega_m
    assert spd == pytest.approx(w_before, rel=0.05)          # synchronised flywheel: speed continuous
    assert mom == pytest.approx(w_before / 3.0, rel=0.05)    # at rest: momentum conserved
    with pytest.raises(ParameterError, match="J_extra"):
        _pmsm_accelerate(json.dumps({"kind": "constant", "value": -J}), n=1)


# -- the named scenarios ------------------------------------------------------------------------

@pytest.mark.slow
def test_pmsm_dob_load_step_rejects_the_load_better_than_without_and_than_the_pi_cascade(tmp_path):
    on = _findings(tmp_path, "pmsm_dob_load_step", duration=0.4)
    off = _findings(tmp_path, "pmsm_dob_load_step", duration=0.4, dob_feedback=False)["dob"]
    foc = _findings(tmp_path, "pmsm_dob_load_step", duration=0.4, controller="foc")["load_step"]
    d = on["dob"]
    assert abs(d["speed_before"] - 100.0) < 0.5 and abs(d["speed_end"] - 100.0) < 0.5
    assert off["dip_from_before"] > 3.0 * d["dip_from_before"]
    assert off["speed_end"] < 80.0                            # the P loop alone droops under the load
    assert foc["dip"] > 2.0 * on["load_step"]["dip"]
    assert on["load_step"]["recovery_time"] < 0.5 * foc["recovery_time"]
    # eq. (9.38): the estimate is the load + the drag (friction, iron loss)
    assert d["T_dis_before"] == pytest.approx(d["friction_before"], abs=0.03)
    assert d["T_dis_after"] == pytest.approx(d["expected_after"], abs=0.05)


@pytest.mark.slow
def test_pmsm_instantaneous_speed_resolves_what_counting_cannot(tmp_path):
    m = _findings(tmp_path, "pmsm_instantaneous_speed", duration=0.35, t_load=0.22)["instantaneous_speed"]
    for r in m["windows"]:
        assert r["count_T2"] > 10 * r["observer"]
        assert r["observer"] < 0.8 * r["count_T1"]
        assert r["mean_observer"] == pytest.approx(r["mean_count_T1"], abs=0.5)


@pytest.mark.slow
def test_pmsm_dob_on_the_observer_speed_halves_the_torque_noise_at_the_same_dip(tmp_path):
    obs = _findings(tmp_path, "pmsm_dob_observer_speed", duration=0.35)["motion_noise"]
    enc = _findings(tmp_path, "pmsm_dob_observer_speed", duration=0.35, speed_source="encoder",
                    g=60.0)["motion_noise"]
    quantum = 2 * math.pi / (1024 * 0.005)          # resolution of the 5 ms counted speed
    assert obs["window"]["i_ref_spread"] < 0.6 * enc["window"]["i_ref_spread"]
    assert obs["dip_counted_5ms"] <= enc["dip_counted_5ms"] + 1.01 * quantum
    assert abs(obs["window_after"]["speed_mean_10ms"] - 100.0) < 0.5


@pytest.mark.slow
def test_pmsm_str_follows_the_flywheel_and_keeps_the_step_response(tmp_path):
    kw = dict(t_up=0.6, t_down=1.2, duration=1.8)
    st = _findings(tmp_path, "pmsm_str_inertia_switch", **kw)["str_switch"]["segments"]
    fixed = _findings(tmp_path, "pmsm_str_inertia_switch", identify=False, **kw)["str_switch"]["segments"]
    for g in st:
        assert g["J_end"] == pytest.approx(g["J_plant"], rel=0.04)
        assert abs(g["mean_ratio_from_0p3s"] - 1.0) < 0.02      # no quantisation bias (it was 3-7 % low)
    assert st[1]["t_within_5pc_after_switch"] < 0.3 and st[2]["t_within_5pc_after_switch"] < 0.3
    assert st[1]["overshoot"] < 3.0 < 10.0 < fixed[1]["overshoot"]


@pytest.mark.slow
def test_pmsm_identifier_in_the_seeds_torque_form_reads_low(tmp_path):
    """The seed's (9.52) puts the least-squares error in torque units, while the encoder's
    quantisation sits in the acceleration change (its regressor): on the PMSM it reads low;
    the acceleration form (the STR's default) does not."""
    kw = dict(t_up=5.0, t_down=6.0, duration=1.0, harmonics=False, cogging=False)
    seed = _findings(tmp_path, "pmsm_str_inertia_switch", identifier_form="torque", **kw)["str_switch"]["segments"]
    ours = _findings(tmp_path, "pmsm_str_inertia_switch", **kw)["str_switch"]["segments"]
    assert len(seed) == len(ours) == 1                         # the switches lie after the end
    assert seed[0]["mean_ratio_from_0p3s"] < 0.975
    assert abs(ours[0]["mean_ratio_from_0p3s"] - 1.0) < 0.015


def test_dc_dob_on_the_observer_speed_rejects_a_load_step():
    """The observer-fed DOB is machine-agnostic: on the DC servo's core with a 1024-count encoder
    it holds the speed through a 1 N m step, its torque-current noise below the encoder-fed loop's."""
    import numpy as np

    from drive_control.robust_motion import RobustAccelerationController
    from drive_core.machines import load_machine_with_overrides
    from drive_plant.dc_plant import DCDrivePlant

    spec = load_machine_with_overrides("festo_emms_as_70", {"sensors": {"encoder_cpr": 1024}})
    runs = {}
    for src in ("encoder", "observer"):
        plant = DCDrivePlant(spec, 1e-4)
        c = RobustAccelerationController(spec, 1e-4, g=2 * math.pi * 100, speed_source=src, K=10,
                                         angle_resolution=2 * math.pi / 1024)
        w, i = [], []
        for k in range(3000):
            m = plant.measure()
            u = c.step_values(150.0, m.theta_m if src == "observer" else m.omega_m, m.i_a, 8.0,
                              plant.converter.V_dc)
            plant.step(u.v_ref, 1.0 if k >= 2000 else 0.0)
            w.append(plant.truth().omega_m)
            i.append(u.i_ref)
        runs[src] = (np.array(w), np.array(i))
    for src, (w, i) in runs.items():
        assert abs(np.mean(w[2600:]) - 150.0) < 1.0, src          # no steady error under the load
        assert 150.0 - np.min(w[2000:]) < 30.0, src
    assert np.std(runs["observer"][1][1500:2000]) < 0.7 * np.std(runs["encoder"][1][1500:2000])


@pytest.mark.slow
def test_dc_dob_on_the_observer_speed_scenario(tmp_path):
    """dob_observer_speed (DC servo, 1024 counts/rev, g = 2 pi 100, K = 10): the observer-fed
    DOB has about 0.6 x the current-reference noise of the encoder-fed one and holds the speed
    under the load, but its dip is larger (the observer's disturbance estimate catches the step
    a few read-outs late): the gain is in the torque noise, not in the stiffness."""
    obs = _findings(tmp_path, "dob_observer_speed", duration=0.35)
    enc = _findings(tmp_path, "dob_observer_speed", duration=0.35, speed_source="encoder")
    no, ne = obs["motion_noise"], enc["motion_noise"]
    assert no["window"]["i_ref_spread"] < 0.7 * ne["window"]["i_ref_spread"]
    assert no["window"]["T_dis_spread"] < 0.7 * ne["window"]["T_dis_spread"]
    assert no["dip_counted_5ms"] > ne["dip_counted_5ms"] + 2 * 2 * math.pi / (1024 * 0.005)
    for m in (obs, enc):
        assert abs(m["dob"]["speed_end"] - 150.0) < 0.5
        assert m["dob"]["T_dis_after"] == pytest.approx(m["dob"]["expected_after"], abs=0.02)
    with pytest.raises(ParameterError, match="speed_source"):
        scenarios.make("dob_observer_speed", speed_source="tacho")


@pytest.mark.slow
def test_pmsm_str_recovers_from_a_flywheel_clutched_in_at_rest(tmp_path):
    """coupling=momentum: the speed drops to a third, which the identifier reads as a tiny inertia
    for a moment; with the PMSM-scaled min_excitation the soft loop still excites it enough to
    come back (with the DC servo's 200 rad/s^2 it stayed stuck at 0.2 J_n)."""
    st = _findings(tmp_path, "pmsm_str_inertia_switch", coupling="momentum", t_up=0.6, t_down=1.2,
                   duration=1.8)["str_switch"]["segments"]
    assert st[1]["J_end"] == pytest.approx(st[1]["J_plant"], rel=0.06)
    assert st[2]["J_end"] == pytest.approx(st[2]["J_plant"], rel=0.06)
