"""drive_diagnosis on the induction machine: residual equations, deep-bar and thermal fits, end to end.

* the IM residual equations vanish on an exact simulation of the T circuit by an independent
  model (tests/exact_im.py), and do not when the nominal Rr is 5 % off;
* the deep-bar effect is named and its bar share recovered on synthetic data from the rig's
  own deep-bar rotor physics (drive_plant's InductionMotor + DeepBarRotor, V/f supply at
  reduced flux and a load step: slip frequencies up to ~30 Hz), and a plain T circuit gives
  "nothing missing";
* ``rig diagnose`` on a short benchmark recording of the IM rig with the deep bar hidden
  (integration: a separate process).
"""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from drive_core.machines import load_machine
from drive_diagnosis import effects as fx
from drive_diagnosis.equations import build
from drive_diagnosis.fit import Selector
from drive_diagnosis.im_equations import IMNominal, IMVariation
from drive_diagnosis.signals import DriveSignals, NominalModel, clarke
from tests.exact_im import ExactIM
from tests.rigcli import HANG_S

DT = 2e-4
IM = "aeg_eam90sy4"


def _vf_voltage(t: float, f_end: float = 20.0, t_ramp: float = 0.6, v_per_hz: float = 2.5):
    """A V/f supply at reduced flux: frequency ramp to ``f_end``, boost at low frequency."""
    f = f_end * min(t / t_ramp, 1.0)
    return f, 8.0 + v_per_hz * f


def _signals(t, i_ab, v_ab, w, T_L, spec):
    """DriveSignals of a simulated IM run (currents and speed sampled at t_k, voltages held
    over [t_k, t_k+1])."""
    ia = i_ab[:, 0]
    ib = -0.5 * i_ab[:, 0] + 0.5 * math.sqrt(3) * i_ab[:, 1]
    ic = -ia - ib
    th = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * DT)])
    sig = DriveSignals("induction", t, DT, th, w, False, i_abc=np.stack([ia, ib, ic], 1),
                       v_source="command", T_L=T_L)
    sig.i_alpha, sig.i_beta = clarke(ia, ib, ic)
    sig.v_s = v_ab[:, 0] + 1j * v_ab[:, 1]
    return sig


def _exact_run(t_end=0.6):
    spec = load_machine(IM)
    P = spec.parameters
    plant = ExactIM(P, n_sub=4)
    t = np.arange(0.0, t_end, DT)
    i_ab, v_ab, w, T_L = [], [], [], []
    phase = 0.0
    for tk in t:
        isa, isb, _, _ = plant.currents()
        i_ab.append((isa, isb))
        w.append(plant.w)
        f, V = _vf_voltage(tk)
        ua, ub = V * math.cos(phase), V * math.sin(phase)
        TL = 2.0 if tk > 0.4 else 0.0
        v_ab.append((ua, ub))
        T_L.append(TL)
        plant.step(DT, ua, ub, TL)
        phase += 2 * math.pi * f * DT
    return spec, t, np.array(i_ab), np.array(v_ab), np.array(w), np.array(T_L)


def test_im_residuals_vanish_on_an_exact_simulation():
    spec, t, i_ab, v_ab, w, T_L = _exact_run()
    sig = _signals(t, i_ab, v_ab, w, T_L, spec)
    ctx = build(sig, NominalModel(spec, IMNominal()))
    v_rms = float(np.sqrt(np.mean(np.abs(sig.v_s) ** 2)))
    T_rms = float(np.sqrt(np.mean(ctx.a["T_e"] ** 2)))
    rms = {}
    for e, scale in (("Ed", v_rms), ("Eq", v_rms), ("M", T_rms)):
        eq = ctx.eqs[e]
        # the torque equation as fitted (low-passed: the centred difference of the speed
        # across the load step is one sample's error)
        y = eq.yf if e == "M" else eq.y
        rms[e] = float(np.sqrt(np.mean(y[eq.mask] ** 2)))
        assert rms[e] < (5e-3 if e == "M" else 2e-3) * scale, (e, rms[e], scale)
    # the same recording against a nominal model with Rr 5 % off: the residual is far larger
    ctx2 = build(_signals(t, i_ab, v_ab, w, T_L, spec),
                 NominalModel(_with(spec, Rr=spec.parameters.Rr * 1.05), IMNominal()))
    eq = ctx2.eqs["Eq"]
    assert float(np.sqrt(np.mean(eq.y[eq.mask] ** 2))) > 10 * rms["Eq"]


def _with(spec, **params):
    import dataclasses
    return dataclasses.replace(spec, parameters=spec.parameters.replace(**params))


def _plant_run(t_end=1.4, seed=0, deep=True, thermal=False):
    """V/f at reduced flux with load steps, from the plant's own IM (drive_plant's
    InductionMotor), its deep-bar rotor and/or its thermal network (heat capacities 1/1000 of
    the machine's: the resistances drift within the run)."""
    from drive_core.im_params import ThermalParams
    from drive_plant.deep_bar import DeepBarRotor
    from drive_plant.induction_motor import InductionMotor, default_substeps
    from drive_plant.thermal import ThermalNetwork

    spec = load_machine(IM)
    P = spec.parameters
    m = InductionMotor(P)
    rotor = DeepBarRotor(P.Rr, P.Llr)
    net = ThermalNetwork(ThermalParams(C_s=3.6, C_r=1.2), P.Rs, P.Rr)
    n_sub = default_substeps(P, DT)
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, t_end, DT)
    i_ab, v_ab, w, T_L = [], [], [], []
    phase, f_slip, Rr, Llr = 0.0, 0.0, P.Rr, P.Llr
    acc = [0.0, 0.0, 0]
    for tk in t:
        isa, isb, ira, irb = m.currents(Llr=Llr)
        pra, prb = m.psi_ra, m.psi_rb
        n2 = pra * pra + prb * prb
        if n2 > 1e-6:
            f_slip = -Rr * (pra * irb - prb * ira) / n2 / (2 * math.pi)
        if deep:
            Rr, Llr = rotor(f_slip, net.theta_r)
        else:
            Rr = net.Rr
        m.Llr = Llr
        isa, isb, ira, irb = m.currents(Llr=Llr)
        i_ab.append((isa + rng.normal(0, 0.003), isb + rng.normal(0, 0.003)))
        w.append(m.omega_m)
        f, V = _vf_voltage(tk, f_end=25.0, t_ramp=0.5, v_per_hz=1.6)
        ua, ub = V * math.cos(phase), V * math.sin(phase)
        TL = 0.0 if tk < 0.7 else (3.0 if tk < 1.05 else 1.0)
        v_ab.append((ua, ub))
        T_L.append(TL)
        m.advance(DT, ua, ub, TL, Rr=Rr, Llr=Llr, substeps=n_sub, Rs=net.Rs)
        phase += 2 * math.pi * f * DT
        if thermal:
            acc[0] += isa * isa + isb * isb
            acc[1] += ira * ira + irb * irb
            acc[2] += 1
            if acc[2] == 50:
                net.step(50 * DT, acc[0] / 50, acc[1] / 50, 2 * math.pi * f, 2 * math.pi * abs(f_slip),
                         abs(m.omega_m))
                acc = [0.0, 0.0, 0]
    sig = _signals(t, np.array(i_ab), np.array(v_ab), np.array(w), np.array(T_L), spec)
    return spec, sig, (net.theta_s - 20.0, net.theta_r - 20.0)


@pytest.fixture(scope="module")
def deep_bar_data():
    return _plant_run()


def _select(ctx):
    sel = Selector(ctx)
    final, _, chosen, _ = sel.select(fx.candidates(ctx))
    out = {}
    for d, th, sd in zip(final.designs, final.theta, final.sd):
        if d.effect.base:
            continue
        for name, params, _ in d.effect.named(th, sd, ctx):
            out[name] = params
    return out


def test_deep_bar_named_and_sized_on_synthetic_data(deep_bar_data):
    spec, sig, _ = deep_bar_data
    ctx = build(sig, NominalModel(spec, IMNominal()))
    f95 = np.percentile(np.abs(ctx.a["f_slip"][ctx.eqs["Eq"].mask]), 95)
    assert f95 > 10.0                      # the excitation reaches the slip where Rr rises
    named = _select(ctx)
    assert set(named) == {"deep_bar"}, named
    assert named["deep_bar"]["share_R"] == pytest.approx(0.75, rel=0.1)


def test_deep_bar_nominal_gives_nothing_missing(deep_bar_data):
    from drive_core.im_params import DeepBarRotorParams
    spec, sig, _ = deep_bar_data
    d = DeepBarRotorParams()
    nom = IMNominal(deep_bar=True, share_R=d.share_R, share_L=d.share_L)
    ctx = build(sig, NominalModel(spec, nom))
    assert _select(ctx) == {}


def test_deep_bar_sensitivity_is_the_secant_of_the_observer(deep_bar_data):
    """The deep-bar regressor predicts the residual change of the full (nonlinear) model."""
    spec, sig, _ = deep_bar_data
    ctx = build(sig, NominalModel(spec, IMNominal()))
    im = ctx.a["im"]
    X = fx.candidates(ctx)[0].regressors(ctx)["Eq"][:, 0]
    exact = im.evaluate(IMVariation(sR=0.5, sL=0.0))["Eq"] - im.base["Eq"]
    m = ctx.eqs["Eq"].mask
    assert np.allclose(-0.5 * X[m], exact[m], atol=1e-9)


def test_thermal_drift_named_and_sized_on_synthetic_data():
    """Rs and Rr drifting through the plant's thermal network (deep bar known to the model):
    named ``thermal_resistance`` only, stator and rotor rises within 15 %."""
    from drive_core.im_params import DeepBarRotorParams
    spec, sig, (dTs, dTr) = _plant_run(thermal=True)
    assert dTs > 20.0 and dTr > 20.0
    d = DeepBarRotorParams()
    ctx = build(sig, NominalModel(spec, IMNominal(deep_bar=True, share_R=d.share_R, share_L=d.share_L)))
    named = _select(ctx)
    assert set(named) == {"thermal_resistance"}, named
    p = named["thermal_resistance"]
    assert p["temperature_rise_K"] == pytest.approx(dTs, rel=0.15)
    assert p["rotor_temperature_rise_K"] == pytest.approx(dTr, rel=0.15)


def test_deep_bar_and_heating_together_sized_after_relinearisation():
    """Both rotor-side effects at once (the plant's deep bar and thermal network, nominal model
    without either): both named; after the Gauss-Newton pass about the fitted model the bar
    share is within 10 % and the stator rise within 15 % -- also when the pass starts from a
    bar share far off (0.4), i.e. the pass itself moves the estimate to the truth."""
    from drive_diagnosis.im_effects import DeepBar, relinearise
    spec, sig, (dTs, dTr) = _plant_run(thermal=True, deep=True)
    ctx = build(sig, NominalModel(spec, IMNominal()))
    sel = Selector(ctx)
    final, _, _, _ = sel.select(fx.candidates(ctx))
    j = next(k for k, d in enumerate(final.designs) if isinstance(d.effect, DeepBar))
    final.theta[j] = np.array(final.theta[j], float)
    final.theta[j][0] = 0.4
    final.theta, final.sd = relinearise(sel, final, ctx)
    named = {}
    for d, th, sd in zip(final.designs, final.theta, final.sd):
        if not d.effect.base:
            for name, params, _ in d.effect.named(th, sd, ctx):
                named[name] = params
    assert set(named) == {"deep_bar", "thermal_resistance"}, named
    assert named["deep_bar"]["share_R"] == pytest.approx(0.75, rel=0.1)
    assert named["thermal_resistance"]["temperature_rise_K"] == pytest.approx(dTs, rel=0.15)


def test_im_recording_needs_three_phase_currents(tmp_path):
    from drive_core.errors import RigError
    from drive_diagnosis.diagnose import diagnose
    import yaml
    t = np.arange(0, 0.3, 1e-4)
    p = tmp_path / "im.csv"
    np.savetxt(p, np.stack([t, 0 * t, 0 * t], 1), delimiter=",", header="t,ia,omega_m", comments="")
    (tmp_path / "im.yaml").write_text(yaml.safe_dump({"machine": "induction", "parameters": dict(
        Rs=7.5, Rr=4.5, Lls=0.025, Llr=0.025, Lm=0.42, p=2, J=0.008, B=4e-4)}))
    with pytest.raises(RigError, match="missing signal: phase currents ib and ic"):
        diagnose(p)


@pytest.mark.integration
def test_rig_diagnose_names_the_deep_bar_of_an_im_recording(tmp_path):
    """Benchmark excitation (2 s) of the IM rig, the truth plant's deep bar on, the
    description's off; ``rig diagnose`` in its own process names ``deep_bar`` only, with the
    plant's bar share within 15 %, and writes the updated extras file."""
    from drive_diagnosis.bench import _rig, generate

    case = {"index": 0, "kind": "induction", "machine": IM, "hidden": ["deep_bar"], "sizes": {},
            "nominal_overrides": {"parameters": {"Rs": 7.5 * 1.02, "Lm": 0.42 * 0.985}},
            "truth_overrides": {}, "extras": {}, "voltages": True, "seed": 4}
    bag = generate(case, tmp_path)
    js = tmp_path / "d.json"
    r = subprocess.run(_rig() + ["diagnose", str(bag), "--json", str(js)], capture_output=True,
                       text=True, timeout=HANG_S)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(js.read_text())
    assert d["machine"] == "induction"
    assert [e["name"] for e in d["effects"]] == ["deep_bar"]
    assert d["effects"][0]["parameters"]["share_R"] == pytest.approx(0.75, rel=0.15)
    ex = js.with_suffix(".model.extras.yaml")
    assert ex.exists() and "deep_bar: true" in ex.read_text()
    # the updated model (machine file + extras) reproduces the recording: nothing missing
    js2 = tmp_path / "d2.json"
    r = subprocess.run(_rig() + ["diagnose", str(bag), "--model", str(js.with_suffix(".model.yaml")),
                                 "--json", str(js2)], capture_output=True, text=True, timeout=HANG_S)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(js2.read_text())["effects"] == []
