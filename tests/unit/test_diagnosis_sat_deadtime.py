"""drive_diagnosis: PMSM saturation under a large inverter dead time (issue 5).

The recordings come from the rig's own cores, no ROS and no bag: the PMSM drive plant
(:class:`drive_plant.pmsm_plant.PMSMDrivePlant`: the inverter's per-leg error
``-sign(i_x) t_d f_pwm V_dc`` on the true current, the q-axis atan flux map of
``extras.saturation``, sensor noise and ADC quantisation) under the rig's FOC
(:class:`drive_control.pmsm_foc.PMSMFOCController`, designed on the nominal model), written as
a contract CSV with its sidecar and diagnosed by :func:`drive_diagnosis.diagnose.diagnose`.

Before the second passes of :mod:`drive_diagnosis.effects` (the dead time's posterior signs,
its voltage angle, the saturation's atan shape) these recordings lost saturation under a
2.6-3 us dead time, or read i_sat 52 % high (i_sat 12 A, 3 us).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from drive_control.pmsm_foc import PMSMFOCConfig, PMSMFOCController
from drive_core.machines import load_machine, rated_current_amplitude
from drive_core.pmsm_params import PMSMExtras
from drive_diagnosis import effects as fx
from drive_diagnosis.diagnose import diagnose
from drive_diagnosis.equations import build
from drive_diagnosis.signals import load_recording, nominal_model, prepare
from drive_plant.pmsm_plant import PMSMDrivePlant

DT = 1e-4
DURATION = 0.4


def _speed_ref(t: float) -> float:
    return 30.0 if t < 0.15 else (-20.0 if t < 0.3 else 40.0)


def _load(t: float) -> float:
    return 0.0 if t < 0.08 else (4.0 if t < 0.22 else (-3.0 if t < 0.34 else 2.0))


def _record(path, i_sat: float, dead_time: float, seed: int = 3):
    """A 0.4 s recording (reversals, load steps to 4 N m) of a truth plant with ``i_sat``
    [A] (0: linear) and ``dead_time`` [s]; the nominal model is the machine file. Returns the
    CSV path and the true phase currents at each sample (n, 3)."""
    spec = load_machine("grcar_pmac")
    truth = dataclasses.replace(spec, converter=dataclasses.replace(spec.converter, dead_time=dead_time))
    # no iron loss: the diagnoser's nominal model of a sidecar has none
    extras = PMSMExtras.from_mapping({"thermal": {"k_h": 0.0, "k_e": 0.0}, "saturation": {"i_sat_q": i_sat}})
    plant = PMSMDrivePlant(truth, DT, seed=seed, substeps=1, extras=extras)
    P = spec.parameters
    foc = PMSMFOCController(P, PMSMFOCConfig.for_machine(P, spec.converter.V_dc,
                                                         2.0 * rated_current_amplitude(spec)))
    n = int(round(DURATION / DT))
    rows = np.empty((n, 10))
    i_true = np.empty((n, 3))
    for k in range(n):
        t = k * DT
        m = plant.measure()
        i_true[k] = plant.motor.phase_currents()
        o = foc.compute_output(_speed_ref(t), *m.i_abc, m.theta_m, m.omega_m, DT)
        rows[k] = (t, *m.i_abc, o.v_a, o.v_b, o.v_c, m.theta_m, m.omega_m, _load(t))
        plant.step((o.v_a, o.v_b, o.v_c), _load(t), True)
        foc.update(DT)
    np.savetxt(path, rows, delimiter=",", comments="",
               header="t,ia,ib,ic,va_ref,vb_ref,vc_ref,theta_m,omega_m,torque_load_cmd")
    path.with_suffix(".yaml").write_text(yaml.safe_dump(spec.to_mapping()))
    return path, i_true


@pytest.fixture(scope="module")
def strong(tmp_path_factory):
    """i_sat 12 A (L_q,inc down 66 % at rated current) with a 3 us dead time (9 V per leg)."""
    return _record(tmp_path_factory.mktemp("sat_dt") / "strong.csv", 12.0, 3e-6)


def _named(d) -> dict:
    return {e["name"]: e["parameters"] for e in d.effects}


def test_strong_saturation_and_large_dead_time_both_named(strong):
    path, _ = strong
    named = _named(diagnose(path))
    assert set(named) == {"saturation", "dead_time"}, named
    assert named["saturation"]["i_sat_q_A"] == pytest.approx(12.0, rel=0.15)
    assert named["dead_time"]["dead_time_s"] == pytest.approx(3e-6, rel=0.02)


def test_posterior_signs_follow_the_true_current_where_the_reading_cannot(strong):
    """At the zero crossings the reading (noise 0.01 A, ADC quantum 0.02 A) leaves the sign
    open while the dead time chatters the true current through zero; given the period's
    voltage residual the second pass gets the true sign (seed 003 eq. (2) with the
    inverter's per-leg error)."""
    path, i_true = strong
    rec = load_recording(path)
    nom = nominal_model(rec, None)
    ctx = build(prepare(rec, nom), nom)
    E = fx.expected_sign(ctx)
    amb = np.abs(E) < fx.AMBIGUOUS_SIGN
    assert amb.sum() > 100          # the chatter makes many such periods
    dV = 3e-6 * nom.spec.converter.f_pwm * nom.spec.converter.V_dc
    S = fx.posterior_sign(ctx, dV, {e: ctx.eqs[e].y for e in ("Ed", "Eq")})
    truth = np.sign(i_true)
    wrong_first = np.mean(np.abs(E[amb] - truth[amb]) > 0.5)
    wrong_second = np.mean(np.abs(S[amb] - truth[amb]) > 0.5)
    assert wrong_first > 0.2
    assert wrong_second < 0.02
    rows = amb.any(axis=1)          # the periods the second pass leaves as they were
    assert np.array_equal(S[~rows], E[~rows])


@pytest.mark.parametrize("i_sat,dead_time", [(18.0, 2.6e-6), (16.0, 3e-6)])
def test_weaker_saturation_under_a_large_dead_time(tmp_path, i_sat, dead_time):
    path, _ = _record(tmp_path / "rec.csv", i_sat, dead_time)
    named = _named(diagnose(path))
    assert set(named) == {"saturation", "dead_time"}, named
    assert named["saturation"]["i_sat_q_A"] == pytest.approx(i_sat, rel=0.15)
    assert named["dead_time"]["dead_time_s"] == pytest.approx(dead_time, rel=0.02)


def test_dead_time_alone_is_not_called_saturation(tmp_path):
    path, _ = _record(tmp_path / "rec.csv", 0.0, 3e-6)
    named = _named(diagnose(path))
    assert set(named) == {"dead_time"}, named


def test_atan_shape_tends_to_the_first_term_and_iterates_to_a_fixed_point(strong):
    """The second pass's regressor is the atan map's, scaled to ``k = 1/(3 i_sat^2)``: for an
    i_sat far above the currents it is the first pass's ``L (1 - k i^2)``; :meth:`iterate`
    moves the shape to ``i_g / sqrt(a)`` until the amplitude ``a`` is 1."""
    path, _ = strong
    rec = load_recording(path)
    nom = nominal_model(rec, None)
    ctx = build(prepare(rec, nom), nom)
    first = fx.Saturation().regressors(ctx)
    far = fx.Saturation(2000.0).regressors(ctx)
    Lq, iq = nom.spec.parameters.Lq, ctx.a["i_q"]
    assert np.allclose(far["Ed"], first["Ed"], rtol=1e-4, atol=1e-6 * np.max(np.abs(first["Ed"])))
    # Eq: the period's flux change, for a far i_sat the first term's -Lq d(i^3)/dt exactly
    # (the first pass's midpoint form -3 Lq i_m^2 di/dt differs where a period's step is
    # comparable to the current, e.g. the dead time's chatter through zero)
    d3 = -Lq * np.diff(iq ** 3) / DT
    assert np.allclose(far["Eq"][:-1, 0], d3, rtol=1e-4, atol=1e-6 * np.max(np.abs(d3)))
    s = fx.Saturation(15.0)
    k15 = 1.0 / (3.0 * 15.0 ** 2)
    assert s.iterate(np.array([k15]), ctx) is None
    nxt = s.iterate(np.array([0.81 * k15]), ctx)
    assert nxt.i_sat == pytest.approx(15.0 / math.sqrt(0.81))
    assert fx.Saturation().iterate(np.array([k15]), ctx) is None
