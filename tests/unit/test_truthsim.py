"""Tests of the independent truth simulator ``drive_truthsim``.

Physics checks against closed forms (DC no-load speed, PMSM torque, IM equivalent circuit
including the two-loop deep-bar rotor, energy balance), the drive conventions (voltage
reference delay, speed column from the quantised angle, dead-time law), the effects' laws
(cogging orders by FFT, saturation, thermal resistance), and the recording contract (columns,
time, sidecar keys, truth file location, determinism, case distribution, host-polled log,
public shapes).  Short durations only.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

from drive_truthsim import complete_case, draw_cases, generate, public_shapes
from drive_truthsim import effects, params, plant, simulate
from drive_truthsim.plant import rk4

ALLOWED = ["t", "ia", "ib", "ic", "id", "iq", "va", "vb", "vc", "va_ref", "vb_ref", "vc_ref",
           "theta_m", "omega_m", "torque_load_cmd", "temp_stator", "omega_ref"]

DC_TP = dict(R=1.2, L=2.5e-3, Ke=0.1375, Kt=0.1375, J=2.5e-4, B=2.0e-5)
PM_TP = dict(R=1.1, Ld=5.5e-3, Lq=7.0e-3, psi_pm=0.09, p=4, J=4e-4, B=1.5e-4)
IM_TP = dict(Rs=4.4, Rr=3.4, Lls=0.021, Llr=0.021, Lm=0.40, p=2, J=0.01, B=0.002)


def _read(csv):
    with open(csv) as f:
        head = f.readline().strip().split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    return head, {c: data[:, i] for i, c in enumerate(head)}


# ------------------------------------------------------------------ machine physics

def test_dc_no_load_speed_is_v_over_ke_minus_friction():
    Tc, Ts, vs = 0.02, 0.03, 5.0
    laws = dict(coulomb_friction=dict(T_c=Tc, T_s=Ts, v_s=vs, w_eps=0.01))
    pl = plant.make_dc(DC_TP, laws, tau_L=1e-3, T0=25.0)
    V = 24.0
    pl.u[0], pl.u[1] = V, 0.0
    x = pl.advance(list(pl.x0), 5e-5, 20000)          # 1 s >> the 16 ms time constant
    R, Ke, Kt, B = DC_TP["R"], DC_TP["Ke"], DC_TP["Kt"], DC_TP["B"]
    # V = R i + Ke w,  Kt i = B w + T_c  =>  w = (Kt V - R T_c)/(Kt Ke + R B)
    w_exp = (Kt * V - R * Tc) / (Kt * Ke + R * B)
    assert x[1] == pytest.approx(w_exp, rel=1e-7)
    assert x[0] == pytest.approx((B * w_exp + Tc) / Kt, rel=1e-6)
    # and the friction really is there: without it the speed is higher by R T_c/(Kt Ke + R B)
    assert V / Ke - x[1] > 0.9 * R * Tc / (Kt * Ke + R * B)


def test_pmsm_torque_is_magnet_plus_reluctance():
    pl = plant.make_pmsm(PM_TP, {}, tau_L=1e-3, T0=25.0)
    rng = np.random.default_rng(1)
    p, psi, Ld, Lq = 4, 0.09, 5.5e-3, 7.0e-3
    for _ in range(20):
        x = list(pl.x0)
        x[0], x[1] = rng.uniform(-8, 8, 2)
        x[2], x[3] = rng.uniform(-300, 300), rng.uniform(0, 50)
        x[4] = rng.uniform(-2, 2)
        T_exp = 1.5 * p * (psi * x[1] + (Ld - Lq) * x[0] * x[1])
        assert pl.torque(x) == pytest.approx(T_exp, rel=1e-12)
        # and it drives the shaft: J dw/dt = T - B w - T_L
        dw = pl.rhs(x)[2]
        assert dw * PM_TP["J"] == pytest.approx(T_exp - PM_TP["B"] * x[2] - x[4], rel=1e-9, abs=1e-12)
    # the voltage equations in steady state: u_q = R i_q + w_e (Ld i_d + psi)
    x = list(pl.x0)
    x[0], x[1], x[2], x[3] = -1.0, 3.0, 200.0, 0.3
    we, the = p * 200.0, p * 0.3
    vd = PM_TP["R"] * -1.0 - we * Lq * 3.0
    vq = PM_TP["R"] * 3.0 + we * (Ld * -1.0 + psi)
    al, be = vd * math.cos(the) - vq * math.sin(the), vd * math.sin(the) + vq * math.cos(the)
    pl.u[0:3] = [al, -0.5 * al + math.sqrt(3) / 2 * be, -0.5 * al - math.sqrt(3) / 2 * be]
    d = pl.rhs(x)
    assert abs(d[0]) < 1e-9 and abs(d[1]) < 1e-9


def _im_open_loop(tp, laws, f, V_pk, T_L, t_end=1.0, h=1e-4):
    pl = plant.make_im(tp, laws, tau_L=1e-3, T0=25.0)
    x = list(pl.x0)
    ws = 2 * math.pi * f
    x[6] = 0.97 * ws / tp["p"]
    x[8] = T_L
    pl.u[3] = T_L
    n = int(round(t_end / h))
    ia = []
    for k in range(n):
        tm = (k + 0.5) * h
        pl.u[0] = V_pk * math.cos(ws * tm)
        pl.u[1] = V_pk * math.cos(ws * tm - 2 * math.pi / 3)
        pl.u[2] = V_pk * math.cos(ws * tm + 2 * math.pi / 3)
        x = rk4(pl.rhs, x, h)
        if k >= n - int(round(1 / f / h)):
            ia.append(pl.phase_currents(x)[0])
    return x, np.array(ia)


def _circuit(tp, rotor, f, V_rms, s):
    """Textbook T-equivalent circuit; ``rotor``: list of (R, L) branches in parallel."""
    w = 2 * math.pi * f
    Zr = 1 / sum(1 / (R / s + 1j * w * L) for R, L in rotor)
    Zm = 1j * w * tp["Lm"]
    Zp = Zm * Zr / (Zm + Zr)
    Is = V_rms / (tp["Rs"] + 1j * w * tp["Lls"] + Zp)
    E = Is * Zp
    P_ag = 3 * abs(E) ** 2 * (1 / Zr).real
    return P_ag / (w / tp["p"]), abs(Is)


@pytest.mark.parametrize("deep", [False, True])
def test_im_steady_state_matches_equivalent_circuit(deep):
    f, V_pk, T_L = 50.0, 326.6, 6.0
    laws = {}
    rotor = [(IM_TP["Rr"], IM_TP["Llr"])]
    if deep:
        db = effects.double_cage(IM_TP["Rr"], IM_TP["Llr"], 0.5)
        laws["deep_bar"] = db
        rotor = [(db["R1"], db["L1"]), (db["R2"], db["L2"])]
    x, ia = _im_open_loop(IM_TP, laws, f, V_pk, T_L)
    ws = 2 * math.pi * f / IM_TP["p"]
    s = brentq(lambda s: _circuit(IM_TP, rotor, f, V_pk / math.sqrt(2), s)[0]
               - T_L - IM_TP["B"] * (1 - s) * ws, 1e-4, 0.3)
    T, I = _circuit(IM_TP, rotor, f, V_pk / math.sqrt(2), s)
    s_sim = 1 - x[6] / ws
    assert s_sim == pytest.approx(s, rel=2e-3)
    assert np.max(np.abs(ia)) == pytest.approx(math.sqrt(2) * I, rel=3e-3)
    if not deep:  # the same point from the package's own nameplate routine
        op = params.im_operating_point(IM_TP, V_pk / math.sqrt(2) * math.sqrt(3), f, s)
        assert op["T"] == pytest.approx(T, rel=1e-9)


def test_deep_bar_ladder_equals_single_cage_at_zero_slip_frequency():
    db = effects.double_cage(3.4, 0.021, 0.5)
    tab = {r["f_Hz"]: r for r in db["table"]}
    assert tab[0.0]["R_eq"] == pytest.approx(3.4, rel=1e-9)
    assert tab[0.0]["L_eq"] == pytest.approx(0.021, rel=1e-9)
    assert tab[50.0]["R_eq"] == pytest.approx(1.5 * 3.4, rel=1e-6)
    R = [tab[f]["R_eq"] for f in (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)]
    assert all(b > a for a, b in zip(R, R[1:]))
    assert tab[10.0]["R_eq"] > 1.03 * 3.4      # visible at slip frequencies a drive reaches
    assert db["share_R"] == pytest.approx(1 - 1 / 1.5, rel=1e-6)


def _energy_residual(case):
    S = simulate.setup(complete_case(case))
    D = simulate.run(S)
    x = D["x_end"]
    e = S.plant.I_E
    E_in = x[e]
    if S.machine == "pmsm":
        out = x[e + 1] + x[e + 2] + x[e + 3] + x[e + 4]
    else:
        out = x[e + 1] + x[e + 2] + x[e + 3]
    stored = S.plant.stored_energy(x)
    scale = abs(E_in) + x[e + 1] + abs(x[e + 3])
    return (E_in - out - stored) / scale, scale


@pytest.mark.parametrize("machine,eff", [("dc", []), ("pmsm", []), ("induction", []),
                                         ("pmsm", ["flux_harmonics", "cogging"]),
                                         ("dc", ["coulomb_friction", "dead_time"])])
def test_energy_balance(machine, eff):
    rel, scale = _energy_residual(dict(machine=machine, seed=11, duration=0.6, effects=eff,
                                       voltage_ref_delay=1.0))
    assert scale > 1.0                       # a real run with energy flowing
    assert abs(rel) < 1e-5


# --------------------------------------------------------------- drive conventions

@pytest.mark.parametrize("d", [0.0, 0.5, 1.0, 1.5])
def test_voltage_reference_delay(d):
    S = simulate.setup(complete_case(dict(machine="pmsm", seed=4, duration=0.3,
                                          voltage_ref_delay=d, effects=[])))
    D = simulate.run(S)
    v, va = D["v_ref"], D["v_app"]
    vp = np.vstack([np.zeros((2, 3)), v])           # v_{k-1} = vp[k+1], v_{k-2} = vp[k]
    k = np.arange(len(v))
    exp = {0.0: v, 0.5: 0.5 * (vp[k + 1] + v), 1.0: vp[k + 1], 1.5: 0.5 * (vp[k] + vp[k + 1])}[d]
    assert np.max(np.abs(va - exp)) < 1e-9 * max(1.0, np.max(np.abs(v)))
    assert np.max(np.abs(v)) > 1.0
    if d > 0:   # really delayed: not equal to the undelayed reference
        assert np.max(np.abs(va - v)) > 0.1


def test_voltage_delay_in_the_csv(tmp_path):
    case = dict(machine="dc", seed=8, duration=0.1, voltage_ref_delay=1.0, effects=[],
                columns=dict(applied_voltage=True), logging=dict(mode="decimated", decimation=1))
    head, c = _read(generate(case, tmp_path))
    assert np.max(np.abs(c["va"][1:] - c["va_ref"][:-1])) < 1e-5 * np.max(np.abs(c["va_ref"]))
    # a step in the reference shows up one period later
    k = int(np.argmax(np.abs(np.diff(c["va_ref"])))) + 1
    assert abs(c["va"][k + 1] - c["va"][k]) > 0.5 * abs(c["va_ref"][k] - c["va_ref"][k - 1])


def test_speed_column_is_filtered_difference_of_quantised_angle(tmp_path):
    case = dict(machine="pmsm", seed=21, duration=0.3, effects=[],
                logging=dict(mode="decimated", decimation=1),
                sensors=dict(encoder_cpr=4096, speed_filter_tau=8e-4, encoder_latency=0.3))
    csv = generate(case, tmp_path)
    head, c = _read(csv)
    tr = json.loads((tmp_path / "truth" / (csv.stem + ".json")).read_text())
    Tc, tau = tr["timing"]["control_period"], tr["timing"]["speed_filter_tau"]
    q = 2 * math.pi / tr["sensors"]["encoder_cpr"]
    th = c["theta_m"]
    counts = th / q
    assert np.max(np.abs(counts - np.round(counts))) < 1e-4        # on the encoder grid
    a = 1 - math.exp(-Tc / tau)
    raw = np.concatenate([[0.0], np.diff(th) / Tc])
    w = np.zeros_like(raw)
    for k in range(1, len(raw)):
        w[k] = w[k - 1] + a * (raw[k] - w[k - 1])
    assert np.max(np.abs(w - c["omega_m"])) < 1e-4 * max(1.0, np.max(np.abs(w)))
    assert np.max(np.abs(c["omega_m"])) > 10.0


def test_encoder_latency_and_quantisation():
    lam = 0.4
    S = simulate.setup(complete_case(dict(machine="dc", seed=6, duration=0.6, effects=[],
                                          sensors=dict(encoder_latency=lam, encoder_cpr=65536))))
    D = simulate.run(S)
    q = 2 * math.pi / 65536
    th_read = D["theta_true"] - D["omega_true"] * lam * S.Tc      # angle lam periods earlier
    pred = np.floor(th_read / q)
    got = np.round(D["theta_q"] / q)
    moving = np.abs(D["omega_true"]) > 3.0
    assert moving.sum() > 1000
    assert np.mean(pred[moving] == got[moving]) > 0.99
    no_lat = np.floor(D["theta_true"] / q)
    assert np.mean(no_lat[moving] == got[moving]) < 0.5              # the latency matters


def test_dead_time_law():
    Ve, i0 = 2.0, 0.2
    pl = plant.make_dc(DC_TP, dict(dead_time=dict(V_e=Ve, i0=i0)), 1e-3, 25.0)
    x = list(pl.x0)
    for i in (-2.0, -0.1, 0.0, 0.05, 1.0):
        x[0] = i
        pl.u[0] = 10.0
        assert pl.rhs(x)[10] == pytest.approx(10.0 - Ve * math.tanh(i / i0), abs=1e-12)
    pl = plant.make_pmsm(PM_TP, dict(dead_time=dict(V_e=Ve, i0=i0)), 1e-3, 25.0)
    x = list(pl.x0)
    x[0], x[1], x[3] = 0.3, 2.0, 0.7
    ref = [5.0, -1.0, -4.0]
    pl.u[0:3] = ref
    e = [-Ve * math.tanh(i / i0) for i in pl.phase_currents(x)]
    app = pl.rhs(x)[12:15]
    for j in range(3):
        assert app[j] == pytest.approx(ref[j] + e[j] - sum(e) / 3, abs=1e-12)


# ------------------------------------------------------------------ effects' laws

def test_cogging_orders_by_fft():
    terms = effects.cogging_terms(np.random.default_rng(3), 24, 0.05)
    pl = plant.make_pmsm(PM_TP, dict(cogging=terms), 1e-3, 25.0)
    n = 2048
    th = np.arange(n) * 2 * math.pi / n
    T = np.empty(n)
    x = list(pl.x0)
    for k in range(n):
        x[3] = th[k]
        T[k] = pl.cogging(x)
    spec = np.abs(np.fft.rfft(T)) * 2 / n
    peaks = sorted(np.argsort(spec)[-3:].tolist())
    assert peaks == [24, 48, 72]
    for k, a in zip(terms["orders"], terms["amplitudes_Nm"]):
        assert spec[k] == pytest.approx(a, rel=1e-9)
    others = np.delete(spec, [24, 48, 72])
    assert others.max() < 1e-12
    assert np.max(np.abs(T)) == pytest.approx(terms["amplitude_Nm"], rel=1e-3)


def test_generated_cogging_uses_lcm_of_slots_and_poles(tmp_path):
    csv = generate(dict(machine="pmsm", seed=2, duration=0.05, effects=["cogging"],
                        variant="pmsm_400w_36s"), tmp_path)
    tr = json.loads((tmp_path / "truth" / (csv.stem + ".json")).read_text())
    cg = tr["effects"][0]
    assert cg["name"] == "cogging"
    assert cg["orders"] == [72, 144, 216]           # lcm(36, 8) = 72
    r = tr["rated"]["T"]
    assert 0.005 * r <= cg["amplitude_Nm"] <= 0.03 * r


def test_saturation_law_and_incremental_inductance():
    a, drop, Ir = 0.45, 0.25, 4.0
    i_s = effects.saturation_is(a, drop, Ir)
    L = lambda i: 1.0 - a + a / (1 + (i / i_s) ** 2)      # secant, per L0
    assert L(Ir) == pytest.approx(1 - drop, rel=1e-12)
    pl = plant.make_pmsm(PM_TP, dict(saturation=dict(a=a, i_s=i_s)), 1e-3, 25.0)
    x = list(pl.x0)
    x[1] = 3.0
    pl.u[0:3] = [0.0, 0.0, 0.0]
    diq = pl.rhs(x)[1]
    psi = lambda i: PM_TP["Lq"] * L(i) * i
    Linc = (psi(3.0 + 1e-6) - psi(3.0 - 1e-6)) / 2e-6
    assert diq == pytest.approx(-PM_TP["R"] * 3.0 / Linc, rel=1e-6)   # at w = 0, u = 0
    assert 1 - Linc / PM_TP["Lq"] == pytest.approx(effects.saturation_incremental_drop(a, i_s, 3.0), rel=1e-6)


def test_thermal_resistance_law_and_rise(tmp_path):
    th = dict(alpha=effects.ALPHA_CU, C_w=1.0, G_wi=0.1, C_fe=4.0, G_fa=0.1, pfe_h=0.0,
              pfe_e=0.0, T_ambient=25.0)
    pl = plant.make_dc(DC_TP, dict(thermal_resistance=th), 1e-3, 25.0)
    x = list(pl.x0)
    x[0], x[4] = 2.0, 75.0
    pl.u[0] = 0.0
    R = -pl.rhs(x)[0] * DC_TP["L"] / 2.0
    assert R == pytest.approx(DC_TP["R"] * (1 + 0.00393 * 50.0), rel=1e-12)
    csv = generate(dict(machine="dc", seed=5, duration=3.0, effects=["thermal_resistance"],
                        variant="dc_servo_170w"), tmp_path)
    tr = json.loads((tmp_path / "truth" / (csv.stem + ".json")).read_text())
    e = tr["effects"][0]
    assert 20.0 <= e["temperature_rise_K"] <= 80.0
    assert e["temperature_rise_K"] == pytest.approx(e["target_rise_K"], rel=0.25)


# ---------------------------------------------------------------- recording contract

def _check_contract(csv, tmp_path):
    head, c = _read(csv)
    assert head[0] == "t"
    assert set(head) <= set(ALLOWED)
    assert head == [k for k in ALLOWED if k in head]            # contract order
    assert np.all(np.diff(c["t"]) > 0)
    assert all(np.all(np.isfinite(v)) for v in c.values())
    sc = yaml.safe_load(csv.with_suffix(".yaml").read_text())
    assert set(sc) <= {"machine", "parameters", "rated", "converter", "sensors", "timing"}
    assert not list(csv.parent.glob(csv.stem + "*.json"))          # truth is not beside it
    tr = json.loads((tmp_path / "truth" / (csv.stem + ".json")).read_text())
    return head, c, sc, tr


def test_csv_sidecar_round_trip(tmp_path):
    csv = generate(dict(machine="pmsm", seed=9, duration=0.3, effects=["dead_time"],
                        columns=dict(applied_voltage=True),
                        sidecar=dict(timing_keys=["control_period", "voltage_ref_delay"])),
                   tmp_path)
    head, c, sc, tr = _check_contract(csv, tmp_path)
    assert head == ["t", "ia", "ib", "ic", "va", "vb", "vc", "va_ref", "vb_ref", "vc_ref",
                    "theta_m", "omega_m", "torque_load_cmd", "omega_ref"]
    assert sc["machine"] == "pmsm"
    assert set(sc["parameters"]) == set(params.SIDECAR_KEYS["pmsm"])
    assert {"T", "I", "V", "omega"} <= set(sc["rated"])
    assert set(sc["timing"]) == {"control_period", "voltage_ref_delay"}
    assert sc["timing"]["voltage_ref_delay"] == tr["timing"]["voltage_ref_delay"]
    assert np.allclose(c["ia"] + c["ib"] + c["ic"], 0, atol=1e-5) or tr["sensors"]["n_current_sensors"] == 3
    assert tr["effect_names"] == ["dead_time"]
    dt = tr["effects"][0]
    assert dt["dead_time_s"] == pytest.approx(dt["V_e"] / (dt["V_dc"] * dt["f_pwm"]))
    assert sc["parameters"]["R"] == tr["nominal"]["R"] != tr["true"]["R"]
    # the applied voltages differ from the references by the dead time (~V_e)
    lag = tr["timing"]["voltage_ref_delay"]
    assert lag in (0.0, 0.5, 1.0, 1.5)


def test_current_controlled_sidecars_have_no_electrical_parameters(tmp_path):
    csv = generate(dict(machine="dc", seed=3, duration=0.2, current_controlled=True,
                        effects=["inertia_error"]), tmp_path)
    head, c, sc, tr = _check_contract(csv, tmp_path)
    assert set(sc["parameters"]) == {"Kt", "J", "B"}
    assert "converter" not in sc
    assert not any(h.startswith("v") for h in head)
    ie = tr["effects"][0]
    assert 0.1 <= abs(ie["relative"]) <= 0.5
    assert tr["true"]["J"] == pytest.approx(tr["nominal"]["J"] * (1 + ie["relative"]))
    csv = generate(dict(machine="pmsm", seed=4, duration=0.2, current_controlled=True,
                        columns=dict(currents="iq", omega=False), effects=["cogging"],
                        name="pm_iq"), tmp_path)
    head, c, sc, tr = _check_contract(csv, tmp_path)
    assert head == ["t", "iq", "theta_m", "torque_load_cmd", "omega_ref"]
    assert set(sc["parameters"]) == {"psi_pm", "p", "J", "B"}
    with pytest.raises(ValueError):
        complete_case(dict(machine="dc", current_controlled=True, effects=["dead_time"]))
    with pytest.raises(ValueError):
        complete_case(dict(machine="dc", effects=["cogging"]))


def test_nominal_differs_from_truth_by_data_sheet_tolerances():
    tol = params.TOLERANCES
    seen = set()
    for seed in range(30):
        for m in ("dc", "pmsm", "induction"):
            S = simulate.setup(complete_case(dict(machine=m, seed=seed, duration=0.01, effects=[])))
            for k, v in S.nom.items():
                if k in ("p", "Ns"):
                    assert S.true[k] == v
                    continue
                t = tol["Ke"] if k == "Kt" else tol[k]
                rel = S.true[k] / v - 1
                assert abs(rel) <= t + 1e-3, (m, k, rel)
                if abs(rel) > 0.5 * t:
                    seen.add(k)
    assert {"R", "L", "J", "B", "Lm", "psi_pm"} <= seen       # the tolerances are used


def test_deterministic_for_a_fixed_seed(tmp_path):
    case = dict(machine="induction", seed=17, duration=0.25, effects=["deep_bar"],
                logging=dict(mode="irregular"))
    p1 = generate(case, tmp_path / "a")
    p2 = generate(case, tmp_path / "b")
    for suf in (".csv", ".yaml"):
        assert p1.with_suffix(suf).read_bytes() == p2.with_suffix(suf).read_bytes()
    t1 = (tmp_path / "a" / "truth" / (p1.stem + ".json")).read_bytes()
    assert t1 == (tmp_path / "b" / "truth" / (p2.stem + ".json")).read_bytes()
    p3 = generate(dict(case, seed=18), tmp_path / "c")
    assert p3.read_bytes() != p1.read_bytes()


def test_draw_cases_distribution():
    cases = draw_cases(400, seed=5)
    json.dumps(cases)
    n = len(cases)
    ne = np.array([len(c["effects"]) for c in cases])
    assert abs(np.mean(ne == 0) - 0.20) < 0.06
    assert abs(np.mean(ne == 1) - 0.65) < 0.07
    assert abs(np.mean(ne == 2) - 0.15) < 0.05
    cc = [c for c in cases if c["current_controlled"]]
    assert abs(len(cc) / n - 0.15) < 0.05
    for c in cases:
        allowed = (effects.EFFECTS_MECH if c["current_controlled"] else effects.EFFECTS_VOLTAGE)[c["machine"]]
        assert set(c["effects"]) <= set(allowed)
        assert c["voltage_ref_delay"] in (0.0, 0.5, 1.0, 1.5)
        assert "effects" not in c["name"] and not any(e in c["name"] for e in effects.ALL_EFFECTS)
    assert all(c["machine"] != "induction" for c in cc)
    assert {c["voltage_ref_delay"] for c in cases} == {0.0, 0.5, 1.0, 1.5}
    frac = lambda f: np.mean([bool(f(c)) for c in cases])
    assert 0.05 < frac(lambda c: c["logging"]["mode"] == "irregular") < 0.25
    assert 0.05 < frac(lambda c: not c["columns"]["omega"]) < 0.25
    assert 0.2 < frac(lambda c: c["sidecar"]["timing_keys"]) < 0.45
    assert frac(lambda c: c["profile"] == "slow") > 0.03
    assert frac(lambda c: c["machine"] == "pmsm" and c["columns"]["currents"] == "iq") > 0.01
    assert frac(lambda c: "deep_bar" in c["effects"]) > 0.01
    assert cases == draw_cases(400, seed=5)


def test_irregular_host_polled_log(tmp_path):
    csv = generate(dict(machine="dc", seed=31, duration=2.0, effects=[],
                        logging=dict(mode="irregular", timestamp="host", n_gaps=1)), tmp_path)
    head, c, sc, tr = _check_contract(csv, tmp_path)
    lg = tr["timing"]["logging"]
    assert 270 <= lg["mean_rate_hz"] <= 440
    rate = len(c["t"]) / 2.0
    assert 0.8 * lg["mean_rate_hz"] < rate < 1.05 * lg["mean_rate_hz"]
    dt = np.diff(c["t"])
    assert dt.max() > 0.04                                   # the gap
    assert np.std(dt[dt < 0.02]) > 0.05 * np.mean(dt[dt < 0.02])   # jitter
    # host stamps are not on the control grid
    Tc = tr["timing"]["control_period"]
    assert np.mean(np.abs(c["t"] / Tc - np.round(c["t"] / Tc)) > 1e-3) > 0.5


def test_closed_loop_tracks_the_speed_reference():
    for m in ("dc", "pmsm", "induction"):
        S = simulate.setup(complete_case(dict(machine=m, seed=12, duration=2.5, effects=[])))
        D = simulate.run(S)
        w, wr = D["omega_true"], D["omega_ref"]
        const = np.abs(np.gradient(wr)) < 1e-12
        n = int(round(0.2 / S.Tc))                   # 0.2 s into a constant stretch
        run = np.convolve(const.astype(float), np.ones(n + 1))[:len(wr)]
        hold = run > n + 0.5                          # the last n + 1 samples all constant
        assert hold.sum() > 500
        err = np.abs(w - wr)[hold]
        assert np.median(err) < 0.02 * S.rated["omega"], m


def test_public_shapes(tmp_path):
    paths = public_shapes(tmp_path, seed=0, scale=0.05)
    assert len(paths) == 13
    head, c = _read(paths[0])
    assert head == ["t", "ia", "theta_m"]
    assert np.allclose(np.diff(c["t"]), 1e-3)
    assert np.max(np.abs(c["theta_m"])) < 1.0                     # metres
    sc = yaml.safe_load(paths[0].with_suffix(".yaml").read_text())
    assert sc == dict(machine="dc", parameters=sc["parameters"])
    assert set(sc["parameters"]) == {"Kt", "J", "B"}
    tr = json.loads((tmp_path / "truth" / "axis_0.json").read_text())
    assert 0.10 < tr["effects"][0]["relative_to_peak_force"] < 0.18
    for p in paths[1:]:
        head, c = _read(p)
        assert head == ["t", "iq", "theta_m"]
        assert np.all(np.diff(c["t"]) > 0)
        sc = yaml.safe_load(p.with_suffix(".yaml").read_text())
        assert sc["machine"] == "pmsm" and set(sc["parameters"]) == {"psi_pm", "p", "J", "B"}
        tr = json.loads((tmp_path / "truth" / (p.stem + ".json")).read_text())
        assert tr["effects"][0]["orders"] == [7, 14, 28, 84]
        assert 200 < len(c["t"]) / c["t"][-1] < 460
