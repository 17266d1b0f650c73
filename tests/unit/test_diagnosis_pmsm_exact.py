"""drive_diagnosis: the PMSM refinement on an exact-model recording (issue 5, Ld and J bias).

The recording comes from the rig's own cores, no ROS and no bag: the PMSM drive plant
(:class:`drive_plant.pmsm_plant.PMSMDrivePlant`, the machine file's sensors: 4096-count
encoder, 12-bit current ADCs with 10 mA noise) under the rig's FOC at ``i_d = 0``
(:class:`drive_control.pmsm_foc.PMSMFOCController`), and the nominal model *is* the truth
(the machine file, no iron loss). Whatever the refinement then fits is bias.
``Ld``: at ``i_d = 0`` under smooth references (the benchmark's excitation) the d current's
  in-band derivative is below the current sensors' noise floor, and ``dLd`` fitted on it came
  out 12-46 % low; the refinement keeps ``Ld`` there
  (:func:`drive_diagnosis.effects.inductance_excited`); under speed and load steps the
  cross-coupling excites the d axis well above the floor and ``Ld`` is refined within 3 %.
(The inertia's 1.3-1.7 % errors-in-variables bias from the encoder quantisation in the
acceleration is not addressed here.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from drive_control.pmsm_foc import PMSMFOCConfig, PMSMFOCController
from drive_core.machines import load_machine, rated_current_amplitude
from drive_core.pmsm_params import PMSMExtras
from drive_diagnosis import effects as fx
from drive_diagnosis.equations import build
from drive_diagnosis.fit import Selector
from drive_diagnosis.signals import load_recording, nominal_model, prepare
from drive_plant.pmsm_plant import PMSMDrivePlant

DT = 1e-4
DURATION = 0.5


def _smooth(t: float) -> tuple[float, float]:
    """Speed reference [rad/s] and load torque [N m]: sinusoids (reversals, +-3 N m)."""
    return 30.0 * math.sin(2 * math.pi * 1.5 * t), 3.0 * math.sin(2 * math.pi * 1.0 * t)


def _steps(t: float) -> tuple[float, float]:
    """Speed reference [rad/s] and load torque [N m]: steps (reversals, load steps to 4 N m)."""
    return (60.0 if t < 0.2 else (-40.0 if t < 0.38 else 80.0),
            0.0 if t < 0.1 else (4.0 if t < 0.27 else (-3.0 if t < 0.42 else 2.0)))


def _record(path, refs, seed: int = 5):
    """A 0.5 s exact-model recording under ``refs(t) -> (omega_ref, T_load)``; CSV with its sidecar."""
    spec = load_machine("grcar_pmac")
    extras = PMSMExtras.from_mapping({"thermal": {"k_h": 0.0, "k_e": 0.0}})
    plant = PMSMDrivePlant(spec, DT, seed=seed, extras=extras)
    P = spec.parameters
    foc = PMSMFOCController(P, PMSMFOCConfig.for_machine(P, spec.converter.V_dc,
                                                         2.0 * rated_current_amplitude(spec)))
    n = int(round(DURATION / DT))
    rows = np.empty((n, 10))
    for k in range(n):
        t = k * DT
        w_ref, T_L = refs(t)
        m = plant.measure()
        o = foc.compute_output(w_ref, *m.i_abc, m.theta_m, m.omega_m, DT)
        rows[k] = (t, *m.i_abc, o.v_a, o.v_b, o.v_c, m.theta_m, m.omega_m, T_L)
        plant.step((o.v_a, o.v_b, o.v_c), T_L, True)
        foc.update(DT)
    np.savetxt(path, rows, delimiter=",", comments="",
               header="t,ia,ib,ic,va_ref,vb_ref,vc_ref,theta_m,omega_m,torque_load_cmd")
    path.with_suffix(".yaml").write_text(yaml.safe_dump(spec.to_mapping()))
    return path


def _fit(path):
    rec = load_recording(path)
    nom = nominal_model(rec)
    ctx = build(prepare(rec, nom), nom)
    sel = Selector(ctx)
    f = sel.fit(sel.base)
    base = sel.base[0].effect
    return ctx, dict(zip(base.params, f.theta[0])), base.held


@pytest.fixture(scope="module")
def exact(tmp_path_factory):
    return _fit(_record(tmp_path_factory.mktemp("pmsm_exact") / "exact.csv", _smooth))


def test_unexcited_d_axis_keeps_Ld_and_refines_R_Lq(exact):
    ctx, th, held = exact
    P = ctx.P
    assert held == ("dLd",)
    assert set(th) == {"dR", "dLq"}
    assert abs(th["dLq"] / P.Lq) < 0.01
    assert abs(th["dR"] / P.R) < 0.03
    eq = ctx.eqs["Ed"]
    floor = fx.current_derivative_floor(ctx, eq)
    assert np.std(eq.filt(ctx.a["did"], ctx.sig.dt)[eq.mask]) < fx.EXCITATION_SNR * floor


def test_without_the_hold_Ld_would_be_biased(exact, monkeypatch):
    """The hold is needed: the same recording with dLd fitted gives an Ld far off."""
    ctx = exact[0]
    monkeypatch.setattr(fx, "inductance_excited", lambda ctx, deriv: True)
    sel = Selector(ctx)
    th = dict(zip(sel.base[0].effect.params, sel.fit(sel.base).theta[0]))
    assert abs(th["dLd"] / ctx.P.Ld) > 0.05


def test_steps_excite_the_d_axis_and_Ld_is_refined_within_3_percent(tmp_path):
    ctx, th, held = _fit(_record(tmp_path / "steps.csv", _steps))
    assert held == ()
    assert abs(th["dLd"] / ctx.P.Ld) < 0.03
    assert abs(th["dLq"] / ctx.P.Lq) < 0.01
