"""drive_diagnosis: the three-phase dead-time regressor is the secant of the nominal inverter.

:func:`drive_diagnosis.effects.deadtime_secant` turns the recorded voltage references through
the nominal :class:`~drive_plant.three_phase_plant.ThreePhaseInverter` (its limit, with the
path's overmodulation setting) at the nominal per-leg error and at the error plus a step:

* in the linear range it is today's linear image ``park(clarke(-sign(i_abc)))``
  (:func:`~drive_diagnosis.effects.dq_deadtime_unit`), on the IM's hexagon and the
  PMSM's circle alike, and the IM's :class:`~drive_diagnosis.effects.DeadTime` has no second
  pass there;
* beyond the hexagon it is the plant's own inverter: the difference of
  ``ThreePhaseInverter.applied_vector`` with and without the added dead time, per sample;
  the limit takes back the part of the error along the reference;
* a dead time hidden in overmodulated references is sized within 0.5 % by the second pass
  (the secant at the fitted size, iterated), where the linear image is biased.

The contexts are synthetic (the regressor needs the references, the currents' signs and the
voltages' angle only); no ROS, no recording.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from drive_core.machines import load_machine
from drive_diagnosis import effects as fx
from drive_diagnosis.equations import Context
from drive_diagnosis.signals import DriveSignals, NominalModel
from drive_plant.three_phase_plant import ThreePhaseInverter

DT = 1e-4
N = 4000


def _context(machine: str, amplitude: float, overmodulation: bool, i_amp: float = 5.0,
             phi: float = -0.4, f_e: float = 25.0, seed: int = 0) -> Context:
    """A context with rotating phase references of ``amplitude`` [V] and phase currents
    lagging by ``phi``, the voltages' angle the references' own (as a flux frame)."""
    name = {"induction": "aeg_eam90sy4", "pmsm": "grcar_pmac"}[machine]
    spec = load_machine(name)
    t = np.arange(N) * DT
    th = 2.0 * math.pi * f_e * t
    ph = np.array([0.0, -2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0])
    v_ref = amplitude * np.cos(th[:, None] + ph[None, :])
    rng = np.random.default_rng(seed)
    i_abc = i_amp * np.cos(th[:, None] + phi + ph[None, :]) + 0.01 * rng.standard_normal((N, 3))
    sig = DriveSignals(machine, t, DT, th / spec.parameters.p, np.full(N, 2 * math.pi * f_e), True,
                       i_abc=i_abc, v_source="command", v_abc_ref=v_ref, overmodulation=overmodulation)
    ctx = Context(sig=sig, model=NominalModel(spec=spec))
    ctx.a["the_mid"] = th + math.pi * f_e * DT
    ctx.a["i_sign"] = i_abc
    return ctx


@pytest.mark.parametrize("machine,over", [("induction", True), ("induction", False), ("pmsm", False)])
def test_secant_is_the_linear_image_in_the_linear_range(machine, over):
    ctx = _context(machine, amplitude=100.0, overmodulation=over)
    E = fx.expected_sign(ctx)
    ld, lq = fx.dq_deadtime_unit(ctx, E)
    for delta in (0.5, 5.0, 20.0):
        ud, uq = fx.deadtime_secant(ctx, E, delta)
        assert np.max(np.abs(ud - ld)) < 1e-9 and np.max(np.abs(uq - lq)) < 1e-9
    dt_eff = fx.DeadTime()
    reg = dt_eff.regressors(ctx)
    assert np.allclose(reg["Ed"][:, 0], -ld, atol=1e-9) and np.allclose(reg["Eq"][:, 0], -lq, atol=1e-9)
    assert not dt_eff.limited(ctx)
    if machine == "induction":
        assert dt_eff.reshaped(np.array([10.0]), ctx) == []


def test_secant_is_the_plant_inverter_beyond_the_hexagon():
    # hexagon radius 321..371 V; generating (the current against the voltage): the error
    # -sign(i_x) points out of the hexagon, and its limit takes it back
    ctx = _context("induction", amplitude=360.0, overmodulation=True, phi=math.pi - 0.4)
    spec = ctx.spec
    s = np.sign(ctx.sig.i_abc)
    td = 2.0e-6
    delta = td * spec.converter.f_pwm * spec.converter.V_dc
    nominal = ThreePhaseInverter(spec.converter, overmodulation=True)
    true = ThreePhaseInverter(dataclasses.replace(spec.converter, dead_time=td), overmodulation=True)
    ref, sig = ctx.sig.v_abc_ref, ctx.sig
    d = np.array([np.subtract(true.applied_vector(tuple(ref[k]), tuple(sig.i_abc[k])),
                              nominal.applied_vector(tuple(ref[k]), tuple(sig.i_abc[k]))) for k in range(N)]) / delta
    the = ctx.a["the_mid"]
    c, sn = np.cos(the), np.sin(the)
    want_d, want_q = c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1]
    ud, uq = fx.deadtime_secant(ctx, s, delta)
    assert np.max(np.abs(ud - want_d)) < 1e-9 and np.max(np.abs(uq - want_q)) < 1e-9
    # and it is not the linear image: the limit takes back much of the error along the
    # reference (the d axis here: the frame is the references' own); with a motoring current
    # at this lag the error points into the hexagon and is kept whole
    assert not fx.DeadTime().limited(_context("induction", amplitude=360.0, overmodulation=True))
    ld, lq = fx.dq_deadtime_unit(ctx, s)
    lim = np.abs(ud - ld) > 1e-6
    assert lim.mean() > 0.5
    assert np.mean(np.abs(ud[lim])) < 0.6 * np.mean(np.abs(ld[lim]))
    assert fx.DeadTime().limited(ctx)


def test_overmodulated_dead_time_sized_by_the_secant_at_its_size():
    """The residual of a hidden 2.07 us dead time (11.5 V per leg) in references at the
    hexagon, generating: the linear image misses the size; the second pass (the secant at the fitted
    size, :meth:`DeadTime.iterate`) recovers it."""
    ctx = _context("induction", amplitude=335.0, overmodulation=True, phi=math.pi - 0.4)
    spec = ctx.spec
    E = fx.expected_sign(ctx)
    dV = 2.07e-6 * spec.converter.f_pwm * spec.converter.V_dc
    ud, uq = fx.deadtime_secant(ctx, E, dV)
    rng = np.random.default_rng(1)
    y = np.concatenate([-dV * ud, -dV * uq]) + 0.05 * rng.standard_normal(2 * N)

    def fitted(eff):
        r = eff.regressors(ctx)
        X = np.concatenate([r["Ed"], r["Eq"]])
        return float(np.linalg.lstsq(X, y, rcond=None)[0][0])

    ld, lq = fx.dq_deadtime_unit(ctx, E)
    lin = float(np.linalg.lstsq(np.concatenate([-ld, -lq])[:, None], y, rcond=None)[0][0])
    assert abs(lin / dV - 1.0) > 0.05
    first = fx.DeadTime()
    th = fitted(first)
    passes = first.reshaped(np.array([th]), ctx)
    assert len(passes) == 1 and passes[0].delta == pytest.approx(th)
    eff = passes[0]
    for _ in range(12):
        th = fitted(eff)
        nxt = eff.iterate(np.array([th]), ctx)
        if nxt is None:
            break
        eff = nxt
    assert th == pytest.approx(dV, rel=0.005)
    assert eff.apply(np.array([th]), ctx, {"converter": {}}) == "converter.dead_time"
