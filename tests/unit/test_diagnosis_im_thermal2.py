"""IM diagnosis, heating beside a deep bar (issue 5): the rotor temperature acts through the
bar ladder as in the plant, and the stator equation is not used where the converter is off.

* ``IMVariation.dT_r`` (the rotor heating of :class:`drive_diagnosis.im_effects.IMThermal`)
  gives, with a deep-bar rotor, exactly the plant's ``DeepBarRotor(f_slip, theta_r)``
  (seed 000 §III.B: the resistivity ``k_T`` scales the ladder, whose skin effect then sits at
  ``f / k_T``), which an additive ``dRr`` does not: the Gauss-Newton pass about a fitted deep
  bar takes the heating's sensitivity through it (bench case: share_R 0.489 -> 0.567 for a
  drawn 0.569);
* after a protection trip (no stator current, the rotor flux decaying) the voltages taken
  from the zero command are not the terminal voltage: ``Ed``/``Eq`` are masked there, ``M``
  is not.
"""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.im_params import ALPHA_ALUMINIUM, DeepBarRotorParams
from drive_core.machines import load_machine
from drive_diagnosis.equations import build
from drive_diagnosis.im_equations import IMModel, IMNominal, IMVariation
from drive_diagnosis.signals import NominalModel
from tests.unit.test_diagnosis_im import IM, _exact_run, _signals


@pytest.fixture(scope="module")
def exact():
    return _exact_run()


def test_rotor_heating_scales_the_bar_ladder_as_the_plant(exact):
    from drive_plant.deep_bar import DeepBarRotor
    spec, t, i_ab, v_ab, w, T_L = exact
    sig = _signals(t, i_ab, v_ab, w, T_L, spec)
    P = spec.parameters
    shares = DeepBarRotorParams(share_R=0.6, share_L=0.5)
    nom = IMNominal(deep_bar=True, share_R=shares.share_R, share_L=shares.share_L)
    im = IMModel(sig, NominalModel(spec, nom), w)
    dT = np.linspace(0.0, 60.0, sig.n)                 # [K] a rotor heating over the run
    b = im.evaluate(IMVariation(dT_r=dT), keep=True)
    rotor = DeepBarRotor(P.Rr, P.Llr, rotor=shares, alpha=im.alpha_r, T_ref=P.T_ref)
    ref = np.array([rotor(f, nom.ambient + d) for f, d in zip(b["f_slip"], dT)])
    assert np.allclose(b["Rr"], ref[:, 0], rtol=1e-9, atol=0.0)
    assert np.allclose(b["Llr"], ref[:, 1], rtol=1e-9, atol=0.0)
    # the same heating as an added resistance (the bar's skin effect at the cold resistivity)
    add = im.evaluate(IMVariation(dRr=ALPHA_ALUMINIUM * P.Rr * dT), keep=True)
    hot = (dT > 40.0) & (np.abs(b["f_slip"]) > 5.0)
    assert hot.sum() > 100
    # the bar's rise over the DC resistance, Rr_T share_R g_R(f / k_T): with k_T = 1.16-1.24
    # (40-60 K) about 1/k_T of the rise at the cold resistivity that an added dRr keeps
    Rr_T = P.Rr * (1.0 + im.alpha_r * dT)
    ratio = (b["Rr"] - Rr_T)[hot] / (add["Rr"] - Rr_T)[hot]
    assert np.all(ratio < 0.9) and np.all(ratio > 0.7)


def test_stator_equation_masked_after_a_trip(exact):
    spec, t, i_ab, v_ab, w, T_L = exact
    i_ab, v_ab = i_ab.copy(), v_ab.copy()
    k_trip = int(0.5 / (t[1] - t[0]))
    # the converter off from 0.5 s: no current, the command zero (the plant's open stator)
    i_ab[k_trip:] = 0.0
    v_ab[k_trip:] = 0.0
    sig = _signals(t, i_ab, v_ab, w, T_L, spec)
    ctx = build(sig, NominalModel(load_machine(IM), IMNominal()))
    ed, eq, m = ctx.eqs["Ed"].mask, ctx.eqs["Eq"].mask, ctx.eqs["M"].mask
    assert ed[:k_trip - 400].any() and eq[:k_trip - 400].any()
    assert not ed[k_trip:].any() and not eq[k_trip:].any()
    # the motion still holds there (T_e = 0 with the current)
    assert m[k_trip:].any()
    # without the trip the same samples are used by the stator equation
    ctx0 = build(_signals(*exact[1:], spec), NominalModel(load_machine(IM), IMNominal()))
    assert ctx0.eqs["Ed"].mask[k_trip:].any()


def test_fitted_rotor_heating_is_the_plant_rotor_at_the_reported_rise(exact):
    """The model change of a fitted ``thermal_resistance`` (what the Gauss-Newton pass
    evaluates) puts the plant's deep-bar rotor at the reported rotor temperature rise."""
    from drive_diagnosis.im_effects import IMThermal, rotor_loss_shape
    from drive_plant.deep_bar import DeepBarRotor
    spec, t, i_ab, v_ab, w, T_L = exact
    P = spec.parameters
    shares = DeepBarRotorParams(share_R=0.6, share_L=0.5)
    nom = IMNominal(deep_bar=True, share_R=shares.share_R, share_L=shares.share_L)
    ctx = build(_signals(t, i_ab, v_ab, w, T_L, spec), NominalModel(spec, nom))
    eff = IMThermal(float("inf"))
    th = np.array([0.5, 0.9])                          # dRs_end, dRr_end [ohm]
    _, dTr = eff._rises(th, ctx)
    var = eff.variation(th, ctx)
    assert np.isscalar(var.dRr) and var.dRr == 0.0     # the heating is a temperature, not an added Rr
    im = ctx.a["im"]
    b = im.evaluate(var, keep=True)
    x = rotor_loss_shape(ctx, eff.tau)
    rotor = DeepBarRotor(P.Rr, P.Llr, rotor=shares, alpha=im.alpha_r, T_ref=P.T_ref)
    ref = np.array([rotor(f, nom.ambient + dTr * xk)[0] for f, xk in zip(b["f_slip"], x)])
    assert dTr == pytest.approx(0.9 / (im.alpha_r * P.Rr))
    assert np.allclose(b["Rr"], ref, rtol=1e-9, atol=0.0)


def test_deep_bar_shares_written_within_the_plants_range():
    """A fitted share above 1 or the R variant's unfitted share_L = 0 is written so that the
    plant's DeepBarRotorParams loads it (shares in (0, 1])."""
    from types import SimpleNamespace

    from drive_core.im_params import DeepBarRotorParams
    from drive_diagnosis.im_effects import MIN_SHARE, DeepBar
    from drive_diagnosis.im_equations import IMNominal

    ctx = SimpleNamespace(a={"im": SimpleNamespace(nom=IMNominal())})
    upd: dict = {}
    text = DeepBar("R").apply(np.array([1.018]), ctx, upd)
    sh = upd["extras"]["deep_bar_shares"]
    assert sh == {"share_R": 1.0, "share_L": MIN_SHARE}
    assert "share_R 1.018 written as 1" in text and "share_L" not in text
    DeepBarRotorParams.from_mapping(sh, "deep_bar_params")
