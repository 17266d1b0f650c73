"""drive_diagnosis: each effect recovered on synthetic data, clean -> nothing missing, I/O checks.

Synthetic recordings are built so that the *nominal* model's equations hold exactly on a
smooth trajectory with reversals (the inputs v and T_L are solved from them), then a known
effect ``Phi theta`` (the library's own signature) and noise are added to the inputs; the
diagnosis must name that effect, and only it, with its size within a few percent.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import RigError
from drive_core.machines import load_machine
from drive_core.pmsm_params import grcar_pmac_extras, CoggingParams, FluxHarmonics
from drive_diagnosis import effects as fx
from drive_diagnosis.equations import build
from drive_diagnosis.fit import Selector
from drive_diagnosis.signals import DriveSignals, NominalModel, _on_grid, uniform_grid

DT = 2e-4
T_END = 1.2


def _trajectory(kind: str, seed: int = 0):
    t = np.arange(0.0, T_END if kind == "dc" else 0.7, DT)
    scale = 1.0 if kind == "dc" else 0.2
    w = scale * (120 * np.sin(2 * np.pi * 0.9 * t) + 40 * np.sin(2 * np.pi * 2.7 * t + 0.3))
    th = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * DT)])
    i = 1.4 * np.sin(2 * np.pi * 1.3 * t + 0.5) + 0.6 * np.sin(2 * np.pi * 11 * t) + 0.3
    return t, th, w, i


def _synthetic(kind: str, effect=None, theta=None, noise=True, seed=0):
    rng = np.random.default_rng(seed)
    t, th, w, i = _trajectory(kind, seed)
    n = len(t)
    if kind == "dc":
        spec = load_machine("festo_emms_as_70")
        model = NominalModel(spec)
        sig = DriveSignals("dc", t, DT, th, w, True, i_a=i, v=np.zeros(n), v_source="command",
                           T_L=np.zeros(n))
    else:
        spec = load_machine("grcar_pmac")
        ex = grcar_pmac_extras().replace(flux=FluxHarmonics(), cogging=CoggingParams())
        model = NominalModel(spec, ex)
        iq = 6 * i
        id_ = 0.3 * np.sin(2 * np.pi * 3 * t)
        the = spec.parameters.p * th
        ia = np.cos(the) * id_ - np.sin(the) * iq
        ib_ = np.cos(the - 2 * np.pi / 3) * id_ - np.sin(the - 2 * np.pi / 3) * iq
        ic = -ia - ib_
        sig = DriveSignals("pmsm", t, DT, th, w, True, i_abc=np.stack([ia, ib_, ic], 1), i_d=id_, i_q=iq,
                           v_d=np.zeros(n), v_q=np.zeros(n), v_source="command", T_L=np.zeros(n))
    ctx0 = build(sig, model)
    # inputs that make the nominal equations hold exactly
    if kind == "dc":
        sig.v = -ctx0.eqs["E"].y.copy()
    else:
        sig.v_d = -ctx0.eqs["Ed"].y.copy()
        sig.v_q = -ctx0.eqs["Eq"].y.copy()
    sig.T_L = ctx0.eqs["M"].y.copy()
    if effect is not None:
        X = effect.regressors(ctx0)
        for eq, cols in X.items():
            add = cols @ np.asarray(theta, float)
            if eq == "E":
                sig.v = sig.v + add
            elif eq == "Ed":
                sig.v_d = sig.v_d + add
            elif eq == "Eq":
                sig.v_q = sig.v_q + add
            elif eq == "M":
                sig.T_L = sig.T_L - add
            elif eq == "Z":
                sig.i_abc = sig.i_abc + add[:, None]
    if noise:
        if kind == "dc":
            sig.v = sig.v + rng.normal(0, 0.5, n)
        else:
            sig.v_d = sig.v_d + rng.normal(0, 0.1, n)
            sig.v_q = sig.v_q + rng.normal(0, 0.1, n)
        sig.T_L = sig.T_L + rng.normal(0, 0.003, n)
    return build(sig, model)


def _named(ctx):
    sel = Selector(ctx)
    final, _, chosen, _ = sel.select(fx.candidates(ctx))
    out = {}
    for d, th, sd in zip(final.designs, final.theta, final.sd):
        if d.effect.base:
            continue
        for name, params, _ in d.effect.named(th, sd, ctx):
            out[name] = (d.effect, th, params)
    return out


DC_CASES = [
    (fx.Coulomb(), [0.05], "coulomb_friction", lambda th, p: th[0], 0.05),
    (fx.Viscous(), [0.0012], "viscous_friction", lambda th, p: th[0], 0.0012),
    (fx.Inertia(), [0.2 * 6.9e-5], "inertia_error", lambda th, p: th[0], 0.2 * 6.9e-5),
    (fx.BackEMF("common"), [0.08], "back_emf_error", lambda th, p: th[0], 0.08),
    (fx.DeadTime(), [5.0], "dead_time", lambda th, p: th[0], 5.0),
    (fx.SensorOffset(), [0.05], "current_sensor_offset", lambda th, p: th[0], 0.05),
    # weakly excited by this trajectory (di/dt is small at high current): noise-limited, sd ~ 15 %
    (fx.Saturation(), [0.05], "saturation", lambda th, p: th[0], 0.05),
    (fx.ThermalResistance(float("inf")), [0.6], "thermal_resistance", lambda th, p: th[0], 0.6),
    (fx.SensorGain(), [1 - 1 / 1.08], "current_sensor_gain", lambda th, p: p["gain"], 1.08),
]


@pytest.mark.parametrize("effect,theta,name,get,truth", DC_CASES, ids=[c[2] for c in DC_CASES])
def test_dc_effect_recovered(effect, theta, name, get, truth):
    ctx = _synthetic("dc", effect, theta)
    named = _named(ctx)
    assert set(named) == {name}, named.keys()
    eff, th, params = named[name]
    assert get(th, params) == pytest.approx(truth, rel={"saturation": 0.3, "thermal_resistance": 0.1}.get(name, 0.05))


PMSM_CASES = [
    (fx.Cogging((24,)), [0.10, -0.05], "cogging", lambda th, p: p["amplitude_Nm"], math.hypot(0.10, 0.05)),
    (fx.FluxHarmonics(), [0.0, 0.0, 0.003, 0.0015], "flux_harmonics", lambda th, p: th[2], 0.003),
    (fx.SensorOffset(), [0.1], "current_sensor_offset", lambda th, p: th[0], 0.1),
]


@pytest.mark.parametrize("effect,theta,name,get,truth", PMSM_CASES, ids=[c[2] for c in PMSM_CASES])
def test_pmsm_effect_recovered(effect, theta, name, get, truth):
    ctx = _synthetic("pmsm", effect, theta)
    named = _named(ctx)
    assert set(named) == {name}, named.keys()
    eff, th, params = named[name]
    assert get(th, params) == pytest.approx(truth, rel=0.05)


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_clean_recording_nothing_missing(kind):
    assert _named(_synthetic(kind, None, None, seed=3)) == {}


def test_two_effects_found_together():
    ctx0 = _synthetic("dc", fx.Coulomb(), [0.05], noise=False)
    sig = ctx0.sig
    sig.v = sig.v + 4.0 * np.sign(sig.i_a)          # plus a 4 V dead-time error
    named = _named(build(sig, ctx0.model))
    assert set(named) == {"coulomb_friction", "dead_time"}
    assert named["dead_time"][1][0] == pytest.approx(4.0, rel=0.05)


def test_thermal_shape_is_normalised_loss_integral():
    ctx = _synthetic("dc", None, None, noise=False)
    x = fx.thermal_shape(ctx, float("inf"))
    assert x[-1] == pytest.approx(1.0) and np.all(np.diff(x) >= 0)


# ------------------------------------------------------------------------ input checks

def test_grid_checks_name_the_problem():
    t = np.arange(0, 1.0, 1e-4)
    g, dt, in_gap, info = uniform_grid(t, "r")
    assert g is t and dt == pytest.approx(1e-4) and in_gap is None and info == {}
    with pytest.raises(RigError, match="too short"):
        uniform_grid(t[:100], "r")
    with pytest.raises(RigError, match="strictly increasing"):
        uniform_grid(np.concatenate([t[:600], t[599:]]), "r")
    # half the samples gone in gaps: refused, naming how much
    with pytest.raises(RigError, match="gaps cover 5[0-9] % of the recording"):
        uniform_grid(np.concatenate([t[:4000], t[9500:]]), "r")


def test_an_irregular_recording_is_resampled_and_its_gaps_left_out():
    """A host poll: 300 Hz +- 20 % jitter, every 7th sample dropped and one 50 ms gap."""
    rng = np.random.default_rng(1)
    d = (1.0 / 300.0) * (1.0 + 0.2 * rng.uniform(-1, 1, 1500))
    t = np.cumsum(d)
    keep = np.ones(len(t), bool)
    keep[::7] = False
    t = t[keep]
    t = np.concatenate([t[t < 1.5], t[t > 1.55]])
    g, dt, in_gap, info = uniform_grid(t, "r")
    assert np.allclose(np.diff(g), dt) and g[0] == t[0] and g[-1] <= t[-1]
    assert dt == pytest.approx(np.median(np.diff(t)))
    # the 50 ms hole is masked; a dropped poll (~2 periods) is a gap too
    assert in_gap[(g > 1.5 + dt) & (g < 1.55 - dt)].all()
    assert info["gaps"] >= 100 and info["segments"] >= 100
    assert 0.05 < info["jitter"] < 0.2 and "resampled" in info["note"]


def test_mixed_rates_interpolated_or_refused():
    t = np.arange(0, 1.0, 1e-4)
    notes = []
    ts = np.arange(0, 1.0, 1e-3)
    x = _on_grid("omega_m", (ts, 2 * ts), t, notes)
    assert np.allclose(x[:-10], 2 * t[:-10], atol=1e-9) and any("mixed rates" in n for n in notes)
    with pytest.raises(RigError, match="slower than the currents"):
        _on_grid("omega_m", (np.arange(0, 1.0, 0.01), np.zeros(100)), t, [])
    xn = 2 * ts
    xn[[10, 500]] = np.nan
    notes = []
    _on_grid("omega_m", (ts, xn), t, notes)
    assert any("NaN" in n for n in notes)
    xn[:100] = np.nan
    with pytest.raises(RigError, match="NaN/inf"):
        _on_grid("omega_m", (ts, xn), t, [])


def _csv(tmp_path, cols: dict, name="rec", machine="festo_emms_as_70"):
    import yaml
    from drive_core.machines import dump_machine
    p = tmp_path / f"{name}.csv"
    keys = list(cols)
    arr = np.stack([cols[k] for k in keys], 1)
    np.savetxt(p, arr, delimiter=",", header=",".join(keys), comments="")
    (tmp_path / f"{name}.yaml").write_text(dump_machine(load_machine(machine)))
    return p


def test_diagnose_refuses_bad_csv(tmp_path):
    from drive_diagnosis import diagnose
    t = np.arange(0, 1.0, 1e-4)
    with pytest.raises(RigError, match="missing signal: phase current ia"):
        diagnose(_csv(tmp_path, {"t": t, "omega_m": 0 * t}, "noi"))
    with pytest.raises(RigError, match="missing signal: shaft position"):
        diagnose(_csv(tmp_path, {"t": t, "ia": 0 * t}, "nomotion"))
    with pytest.raises(RigError, match="too short"):
        diagnose(_csv(tmp_path, {"t": t[:50], "ia": 0 * t[:50], "omega_m": 0 * t[:50]}, "short"))
    bad = 0 * t
    bad[7] = np.nan
    with pytest.raises(RigError, match="NaN"):
        diagnose(_csv(tmp_path, {"t": t, "ia": bad, "omega_m": 0 * t}, "nan"))
    with pytest.raises(RigError, match="does not exist"):
        diagnose(tmp_path / "nothing.csv")
    with pytest.raises(RigError, match="missing signal: phase currents ib and ic"):
        diagnose(_csv(tmp_path, {"t": t, "ia": 0 * t, "omega_m": 0 * t}, "im", machine="aeg_eam90sy4"))


def test_nominal_model_takes_the_plant_stage_extras_from_the_description():
    """A PMSM recording's own description: the plant's harmonics/cogging switches, then its
    ``extras`` sections (drive_plant.pmsm_plant_stage) overlaid; a bad section is named."""
    from types import SimpleNamespace

    from drive_diagnosis.signals import nominal_model

    spec = load_machine("grcar_pmac")

    def rec(plant):
        return SimpleNamespace(description={"nodes": {"plant": {"parameters": plant}}}, machine=spec,
                               source="bag", path="x")

    nom = nominal_model(rec({"harmonics": False, "cogging": False,
                             "extras": '{"cogging": {"a1": 0.05}, "saturation": {"i_sat_q": 30.0}}'}))
    assert nom.extras.cogging.a1 == 0.05 and nom.extras.cogging.b2 == 0.0
    assert nom.extras.flux.psi_q6 == 0.0 and nom.extras.saturation.i_sat_q == 30.0
    assert nominal_model(rec({"cogging": True})).extras.cogging == grcar_pmac_extras().cogging
    with pytest.raises(RigError, match=r"plant\.extras\.saturation\.i_sat_q: must be >= 0"):
        nominal_model(rec({"extras": '{"saturation": {"i_sat_q": -3}}'}))


@pytest.mark.parametrize("target", [20.0, 50.0, 80.0])
def test_pmsm_bench_truth_heats_the_stator_by_the_drawn_rise(target):
    """The benchmark's PMSM truth stator capacity (bench.pmsm_stator_capacity): the stator
    node of PMSMThermalParams, ``C_s dT_s/dt = P_cu R(T_s)/R_ref - G_sa (T_s - T_amb)`` at
    the excitation's mean copper loss, ends the run at the drawn rise (the loss growing with
    the resistance; the old 6 W rule gave 1.7-1.9 x)."""
    from scipy.integrate import solve_ivp

    from drive_core.pmsm_params import PMSMThermalParams
    from drive_diagnosis import bench

    case = {"extras": {"thermal_target_K": target}}
    th = bench.truth_extras(case)["thermal"]
    a = PMSMThermalParams().alpha_cu
    Ps = bench.PMSM_COPPER_LOSS

    def f(t, x):
        return [(Ps * (1.0 + a * x[0]) - th["G_sa"] * x[0]) / th["C_s"]]
    end = solve_ivp(f, (0.0, bench.DURATION), [0.0], rtol=1e-10, atol=1e-10).y[0, -1]
    assert th["G_sr"] == 0.0 and end == pytest.approx(target, rel=0.01)
    assert th["C_s"] > Ps * bench.DURATION / target          # the loss growth is counted
