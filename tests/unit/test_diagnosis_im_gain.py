"""A current-sensor gain of 1-2 % on the induction machine, named apart from a detuned T circuit (issue 5).

Physics (drive_diagnosis.im_equations, "Current the model takes"): with ``i_meas = g i`` the
stator equation on the measured current is that of every impedance scaled by ``1/g`` (the
refinement's uniform direction), while the torque is of degree 2 in the current and 1 in the
impedances; what the refinement leaves in the motion proportional to ``T_e`` is the gain.
Synthetic data: the plant's own IM (drive_plant's InductionMotor, V/f at reduced flux with
load steps, 3 mA current noise; the fixture of test_diagnosis_im), the recorded currents
scaled by the gain, a nominal model detuned by 2-3 % in Rs, Rr, Lls = Llr, Lm, J, B.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from drive_diagnosis import effects as fx
from drive_diagnosis.equations import build
from drive_diagnosis.fit import Selector
from drive_diagnosis.im_effects import IMSensorGain, relinearise
from drive_diagnosis.im_equations import IMNominal, IMVariation
from drive_diagnosis.signals import NominalModel

from test_diagnosis_im import _plant_run, _with


@pytest.fixture(scope="module")
def plain_im():
    """(machine file, signals): the plant's IM without deep bar or heating."""
    spec, sig, _ = _plant_run(deep=False)
    return spec, sig


def _detuned(spec):
    P = spec.parameters
    return _with(spec, Rs=P.Rs * 1.025, Rr=P.Rr * 0.975, Lls=P.Lls * 1.03, Llr=P.Llr * 1.03,
                 Lm=P.Lm * 1.02, J=P.J * 1.03, B=P.B * 0.97)


def _measured(sig, g):
    """The recording with every current sensor's gain ``g`` (``i_meas = g i``)."""
    s = copy.deepcopy(sig)
    s.i_alpha, s.i_beta, s.i_abc = g * s.i_alpha, g * s.i_beta, g * s.i_abc
    return s


def _diagnose(sig, spec):
    """Selection and the Gauss-Newton pass, as :func:`drive_diagnosis.diagnose` runs them:
    ``{name: parameters}`` of the named effects."""
    ctx = build(sig, NominalModel(spec, IMNominal()))
    sel = Selector(ctx)
    final, _, _, _ = sel.select(fx.candidates(ctx))
    final.theta, final.sd = relinearise(sel, final, ctx)
    out = {}
    for d, th, sd in zip(final.designs, final.theta, final.sd):
        if not d.effect.base:
            out.update({name: params for name, params, _ in d.effect.named(th, sd, ctx)})
    return out, final, ctx


def test_gain_is_the_uniform_impedance_scale_in_the_voltages_not_in_the_torque(plain_im):
    """The physics the candidate rests on, checked on the observer: the model on ``(1 - c)
    i_meas`` gives the stator residual of every impedance scaled by ``1 - c`` (exactly), and a
    torque ``(1 - c)^2`` instead of ``(1 - c)`` times the nominal one."""
    spec, sig = plain_im
    ctx = build(sig, NominalModel(spec, IMNominal()))
    im, P, c = ctx.a["im"], spec.parameters, 0.05
    by_gain = im.evaluate(IMVariation(c_i=c))
    by_scale = im.evaluate(IMVariation(dRs=-c * P.Rs, dRr=-c * P.Rr, dLls=-c * P.Lls, dLlr=-c * P.Llr,
                                       dLm=-c * P.Lm))
    m = ctx.eqs["Eq"].mask
    for e in ("Ed", "Eq"):
        # the same voltage residual: v - (1 - c) (Rs i + dpsi_s/dt)
        assert np.allclose(by_gain[e][m], by_scale[e][m], atol=1e-9 * np.abs(sig.v_s).max())
    T0 = im.base["T_e"][m]
    assert np.allclose(by_gain["T_e"][m], (1 - c) ** 2 * T0, atol=1e-9)
    assert np.allclose(by_scale["T_e"][m], (1 - c) * T0, atol=1e-9)


@pytest.mark.parametrize("gain", [1.015, 0.988])
def test_small_gain_named_and_sized_beside_a_detuned_nominal(plain_im, gain):
    spec, sig = plain_im
    named, _, _ = _diagnose(_measured(sig, gain), _detuned(spec))
    assert set(named) == {"current_sensor_gain"}, named
    g = named["current_sensor_gain"]["gain"]
    # within 10 % of the gain's size (measured: 1.0154, 0.9884)
    assert g == pytest.approx(gain, abs=0.1 * abs(gain - 1.0))
    assert named["current_sensor_gain"]["gain_sd"] < 0.005


def test_detuning_alone_names_nothing(plain_im):
    spec, sig = plain_im
    named, final, _ = _diagnose(sig, _detuned(spec))
    assert named == {}


def test_updated_model_with_the_gain_finds_nothing_missing(plain_im):
    """The machine file the diagnosis writes (``sensors.current_gain``, impedances refined on
    the true current): against it the measured current passes the nominal sensor calibration
    (``signals.prepare`` divides the reading by ``current_gain``; tested in
    tests/unit/test_diagnosis_calibration.py), and nothing is missing."""
    spec, sig = plain_im
    gain = 1.015
    measured = _measured(sig, gain)
    named, final, ctx = _diagnose(measured, _detuned(spec))
    upd = {"parameters": dataclasses.asdict(_detuned(spec).parameters), "sensors": {}}
    for d, th in zip(final.designs, final.theta):
        d.effect.apply(th, ctx, upd)
    g = upd["sensors"]["current_gain"]
    assert g == pytest.approx(gain, abs=0.1 * abs(gain - 1.0))
    P = upd["parameters"]
    updated = dataclasses.replace(
        spec, parameters=spec.parameters.replace(**{k: P[k] for k in ("Rs", "Rr", "Lls", "Llr", "Lm", "J")}),
        sensors=spec.sensors.replace(current_gain=g))
    again, _, _ = _diagnose(_measured(sig, gain / g), updated)   # the calibrated reading
    assert again == {}


def test_gain_needs_voltages(plain_im):
    """Without voltages a gain is a torque-constant (Lm) error: not a candidate."""
    spec, sig = plain_im
    s = copy.deepcopy(sig)
    s.v_s, s.v_source = None, "none"
    ctx = build(s, NominalModel(spec, IMNominal()))
    assert not IMSensorGain().applicable(ctx)
    assert not any(isinstance(e, IMSensorGain) for e in fx.candidates(ctx))
