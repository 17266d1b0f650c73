"""The DC plant's winding thermal network (issue 5: winding-resistance drift with temperature).

``C_w dtheta_w/dt = R (1 + alpha_cu theta_w) i_a^2 - G_wa theta_w`` (DCMachineParams, seed 000
eq. (2) one node), advanced once per period by the compiled kernel the per-stage and the
fused runs share. Off by default, and then the parameter vector and the samples are those of
the model without it.
"""

import math

import pytest

from drive_core.errors import ParameterError
from drive_core.machines import ALPHA_COPPER_DC, load_machine, load_machine_with_overrides
from drive_plant.dc_motor import DCMotor
from drive_plant.dc_plant import DCDrivePlant
from drive_rig import scenarios

from test_fused import _assert_identical, _with

THERMAL = {"parameters": {"C_w": 600.0, "G_wa": 0.8}}


def _spec(**extra):
    return load_machine_with_overrides("festo_emms_as_70",
                                       {"parameters": {**THERMAL["parameters"], **extra}})


def test_off_by_default_and_the_parameter_vector_is_the_seed_model():
    spec = load_machine("festo_emms_as_70")
    P = spec.parameters
    assert not P.thermal and "C_w" not in spec.to_mapping()["parameters"]
    m = DCMotor(P)
    assert m.pm[0] == P.R and m.pm[8] == 0.0 and m.theta_w == 0.0
    plant = DCDrivePlant(spec, 1e-4)
    for _ in range(200):
        plant.step(120.0, 0.5)
    assert plant.motor.R_w == P.R and plant.winding_temperature_rise == 0.0


def test_held_current_heats_like_the_closed_form_and_R_follows():
    """Constant current (the network is linear in theta: G_eff = G - R alpha i^2)."""
    spec = _spec()
    P = spec.parameters
    m = DCMotor(P)
    i, dt, n = 2.5, 1e-3, 4000
    C, G, a, R = P.C_w, P.G_wa, P.alpha_w, P.R
    m.i_a = i
    from drive_plant.plant_kernels import winding_advance
    for _ in range(n):
        winding_advance(i, i, dt, m.pm)
    t = n * dt
    Ge = G - R * a * i * i
    expected = R * i * i / Ge * (1.0 - math.exp(-Ge * t / C))
    assert m.theta_w == pytest.approx(expected, rel=1e-9)
    assert m.R_w == pytest.approx(R * (1.0 + ALPHA_COPPER_DC * expected), rel=1e-12)


def test_speedup_compresses_time_and_the_loss_balances_the_stored_heat():
    """k x faster with thermal_speedup = k; in a driven run the Joule energy equals the heat
    stored plus the heat conducted to ambient (energy balance of the network)."""
    spec = _spec()
    P = spec.parameters
    slow = DCDrivePlant(spec, 1e-4, thermal_speedup=1.0)
    fast = DCDrivePlant(spec, 1e-4, thermal_speedup=50.0)
    E_in = E_out = 0.0
    for k in range(3000):
        v = 150.0 if (k // 500) % 2 == 0 else -150.0
        i0 = fast.motor.i_a
        th0, R0 = fast.winding_temperature_rise, fast.motor.R_w
        fast.step(v, 1.0)
        slow.step(v, 1.0)
        i1 = fast.motor.i_a
        th1 = fast.winding_temperature_rise
        # trapezoid of the loss and of the conduction over the period
        E_in += 0.5 * (R0 + fast.motor.R_w) * 0.5 * (i0 * i0 + i1 * i1) * fast.dt
        E_out += P.G_wa * 0.5 * (th0 + th1) * fast.dt
    th_f, th_s = fast.winding_temperature_rise, slow.winding_temperature_rise
    assert th_f > 1.0
    assert th_f / th_s == pytest.approx(50.0, rel=0.02)      # tau >> run: linear in time
    stored = P.C_w / 50.0 * th_f
    assert E_in == pytest.approx(stored + E_out, rel=2e-3)
    # the electrical equation sees the hotter winding: at the same voltage less current
    assert fast.motor.R_w == pytest.approx(P.R * (1 + P.alpha_w * th_f), rel=1e-12)


def test_hotter_winding_draws_less_standstill_current():
    spec = _spec(T_static=2.0, T_coulomb=1.0)       # shaft held by static friction
    hot = DCDrivePlant(spec, 1e-4, thermal_speedup=1.0)
    hot.motor.pm[13] = 60.0                          # start 60 K warm
    hot.motor.pm[0] = spec.parameters.R * (1 + spec.parameters.alpha_w * 60.0)
    cold = DCDrivePlant(load_machine_with_overrides("festo_emms_as_70",
                                                    {"parameters": {"T_static": 2.0, "T_coulomb": 1.0}}), 1e-4)
    for _ in range(400):
        hot.step(10.0, 0.0)
        cold.step(10.0, 0.0)
    assert hot.truth().omega_m == 0.0 and cold.truth().omega_m == 0.0
    assert cold.truth().i_a == pytest.approx(10.0 / spec.parameters.R, rel=1e-6)
    assert hot.truth().i_a == pytest.approx(10.0 / hot.motor.R_w, rel=1e-3)
    assert hot.truth().i_a < 0.82 * cold.truth().i_a


def test_fused_equals_per_stage_with_the_thermal_network_on():
    sc = scenarios.make("load_step")
    sc = _with(sc, "plant", machine_overrides='{"parameters": {"C_w": 600.0, "G_wa": 0.8}}',
               thermal_speedup=500.0)
    _, stages, _ = _assert_identical(sc)
    plant = stages[0].plant
    assert plant.winding_temperature_rise > 0.5


@pytest.mark.parametrize("overrides, words", [
    ({"C_w": 600.0}, "needs both C_w"),
    ({"G_wa": 0.8}, "needs both C_w"),
    ({"alpha_cu": 4e-3}, "without the winding thermal network"),
    ({"C_w": -1.0, "G_wa": 0.8}, "C_w: must be > 0"),
    ({"C_w": 600.0, "G_wa": -0.1}, "G_wa: must be >= 0"),
])
def test_bad_thermal_parameters_are_refused_by_name(overrides, words):
    with pytest.raises(ParameterError, match=words):
        load_machine_with_overrides("festo_emms_as_70", {"parameters": overrides})


def test_bad_speedup_is_refused():
    from drive_plant.dc_plant_stage import DCPlantStage
    with pytest.raises(ParameterError, match="thermal_speedup"):
        DCDrivePlant(_spec(), 1e-4, thermal_speedup=0.5)
    with pytest.raises(ParameterError, match="thermal_speedup"):
        DCPlantStage({"thermal_speedup": float("nan")})


def test_diagnosed_winding_network_reproduces_the_fitted_rise_in_the_plant_kernel():
    """The diagnoser's thermal_resistance fit becomes C_w, G_wa, alpha_cu of the updated DC
    machine file; the plant's network driven by the recorded current ends at the fitted rise."""
    from drive_core.machines import machine_from_mapping
    from drive_diagnosis import effects as fx
    from drive_plant.plant_kernels import motor_parameters, winding_response

    from test_diagnosis import _named, _synthetic

    ctx = _synthetic("dc", fx.ThermalResistance(0.4), [1.2])
    named = _named(ctx)
    assert set(named) == {"thermal_resistance"}
    eff, th, params = named["thermal_resistance"]
    assert params["temperature_rise_K"] == pytest.approx(1.2 / (ALPHA_COPPER_DC * 6.71), rel=0.1)
    upd = {**ctx.spec.to_mapping(), "converter": {}, "sensors": {}}
    eff.apply(th, ctx, upd)
    spec = machine_from_mapping(upd, "updated")
    P = spec.parameters
    assert P.thermal and P.C_w == pytest.approx(params["C_w"]) and P.G_wa == pytest.approx(params["G_wa"])
    assert P.C_w / P.G_wa == pytest.approx(eff.tau, rel=1e-9)
    rise = winding_response(ctx.a["i"].astype(float), ctx.sig.dt, motor_parameters(P))
    assert rise[0] == 0.0
    assert rise[-1] == pytest.approx(params["temperature_rise_K"], rel=1e-3)


def test_with_the_fitted_winding_network_in_the_nominal_model_nothing_is_missing():
    """The DC residual equations use the nominal model's winding network (R_w(t) from the
    measured current through the plant's kernel): the updated model explains the drift."""
    from drive_core.machines import machine_from_mapping
    from drive_diagnosis import effects as fx
    from drive_diagnosis.equations import build
    from drive_diagnosis.signals import NominalModel

    from test_diagnosis import _named, _synthetic

    ctx = _synthetic("dc", fx.ThermalResistance(float("inf")), [1.0])
    eff, th, _ = _named(ctx)["thermal_resistance"]
    upd = {**ctx.spec.to_mapping(), "converter": {}, "sensors": {}}
    eff.apply(th, ctx, upd)
    ctx2 = build(ctx.sig, NominalModel(machine_from_mapping(upd, "updated")))
    assert "R_w" in ctx2.a and ctx2.a["R_w"][-1] > 6.71 * 1.1
    assert _named(ctx2) == {}


def test_a_large_rise_is_sized_on_the_plant_networks_own_shape_and_nothing_else_is_named():
    """An 85 K rise: the loss grows with the resistance, R (1 + alpha_cu theta) i^2 (+33 %
    at the end), so the rise bends upwards; the second pass of the thermal fit takes the
    plant network's own response at the first pass's size as its shape (ThermalResistance.
    reshaped): the winding alone is named, its rise within 2 %, and the refit's shape is the
    plant's response of the written-back network."""
    import numpy as np

    from drive_diagnosis import effects as fx
    from drive_diagnosis.fit import Selector
    from drive_plant.plant_kernels import motor_parameters, winding_response

    from test_diagnosis import DT, _named, _synthetic, _trajectory

    P = load_machine("festo_emms_as_70").parameters
    t, _, _, i = _trajectory("dc")
    tau = 3.0 * t[-1]                      # a time constant of the candidates' grid
    i = np.ascontiguousarray(i, dtype=float)

    def rise(k):
        Q = P.replace(C_w=k * tau, G_wa=k, alpha_cu=P.alpha_w)
        return winding_response(i, DT, motor_parameters(Q))
    lo, hi = 1e-3, 1e2                     # the conductance that heats the winding by 85 K
    for _ in range(80):
        k = math.sqrt(lo * hi)
        lo, hi = (k, hi) if rise(k)[-1] > 85.0 else (lo, k)
    theta = rise(k)
    assert theta[-1] == pytest.approx(85.0, rel=1e-6)
    linear = fx.thermal_shape(_synthetic("dc", noise=False), tau)
    assert np.max(np.abs(theta / theta[-1] - linear)) > 0.03      # the shapes differ visibly
    ctx = _synthetic("dc", fx.ThermalResistance(tau, theta / theta[-1]), [P.R * P.alpha_w * 85.0])
    named = _named(ctx)
    assert set(named) == {"thermal_resistance"}
    eff, th, params = named["thermal_resistance"]
    assert eff.shape is not None and eff.tau == tau
    assert params["temperature_rise_K"] == pytest.approx(85.0, rel=0.02)
    w = eff.winding(th, ctx)
    again = winding_response(i, DT, motor_parameters(P.replace(**w, alpha_cu=P.alpha_w)))
    assert again[-1] == pytest.approx(params["temperature_rise_K"], rel=1e-3)
    assert eff.shape == pytest.approx(again / again[-1], abs=1e-3)
    # the second pass explains the drift better than the first pass's linear shape did
    sel = Selector(ctx)
    first = fx.ThermalResistance(tau)
    from drive_diagnosis.fit import design
    f1 = sel.fit(sel.base + [design(first, ctx)])
    d2, f2 = sel._reshaped(sel.base, design(first, ctx), f1)
    assert d2.effect.shape is not None and f2.score_held < f1.score_held
