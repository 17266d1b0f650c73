"""The base of the PMSM estimator stages (drive_estimators.pmsm_estimator_stage): the nominal
machine, the sample checks and the fault convention, the same for the flux estimator (seed
003), the brushless identifiers and the sensorless angle estimators (seed 001)."""

import math

import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.pmsm_params import grcar_pmac_extras
from drive_estimators.brushless_identifier_stage import BrushlessIdentifierStage
from drive_estimators.brushless_sensorless_stage import BrushlessSensorlessStage
from drive_estimators.pmsm_estimator_stage import PMSMEstimatorStage, abc_to_dq
from drive_estimators.pmsm_flux_estimator_stage import PMSMFluxEstimatorStage

STAGES = (PMSMFluxEstimatorStage, BrushlessIdentifierStage, BrushlessSensorlessStage)
ZERO = {"x": 0.0, "y": 0.0, "z": 0.0}


def _inputs(stage, **changes):
    full = {"phase_currents": dict(ZERO), "phase_voltages": dict(ZERO),
            "shaft": {"position": 0.0, "velocity": 0.0}}
    full.update(changes)
    used = {i.key for i in stage.inputs_used()}
    return {k: v for k, v in full.items() if k in used or v is None}


@pytest.mark.parametrize("cls", STAGES)
def test_every_pmsm_estimator_stage_refuses_a_machine_that_is_not_a_pmsm(cls):
    assert issubclass(cls, PMSMEstimatorStage)
    with pytest.raises(ParameterError, match=rf"{cls.name}\.machine: needs a pmsm machine, got 'dc'"):
        cls({"machine": "festo_emms_as_70"})


@pytest.mark.parametrize("cls", STAGES)
def test_a_lost_or_non_finite_input_is_named_and_drops_the_held_sample(cls):
    st = cls({})
    assert st.step(0, 0, _inputs(st))                       # the first sample is held
    assert st._held is not None
    key = "phase_voltages"
    assert st.step(1, st.dt_ns, {**_inputs(st), key: None}) == {}
    assert "phase voltages lost" in st.faults[-1] and st.faults[-1].startswith("t = 0.000100 s")
    assert st._held is None                                  # nothing left to pair with
    bad = _inputs(st, phase_currents={"x": math.nan, "y": 0.0, "z": 0.0})
    assert st.step(2, 2 * st.dt_ns, bad) == {} and "non-finite input (ia, ib, ic" in st.faults[-1]
    assert st.step(3, 3 * st.dt_ns, _inputs(st))


def test_check_samples_names_the_shaft_and_the_commanded_voltage():
    with pytest.raises(InputError, match=r"phase currents, phase voltages and shaft are needed \(shaft lost\)"):
        PMSMEstimatorStage.check_samples(ZERO, ZERO, None)
    with pytest.raises(InputError, match=r"phase currents and voltage command are needed \(voltage command lost\)"):
        PMSMEstimatorStage.check_samples(ZERO, None, use_shaft=False, voltage="voltage command")
    with pytest.raises(InputError, match="theta_m, omega_m"):
        PMSMEstimatorStage.check_samples(ZERO, ZERO, {"position": math.inf, "velocity": 0.0})


def test_winding_resistance_and_mid_period_voltage():
    st = PMSMFluxEstimatorStage({"resistance_from_temperature": True})
    th = grcar_pmac_extras().thermal
    R = st.winding_resistance({"temperature_stator": {"temperature": th.T_ref + 50.0}})
    assert R == pytest.approx(st.spec.parameters.R * (1.0 + 50.0 * th.alpha_cu), rel=1e-15)
    with pytest.raises(InputError, match="stator temperature missing"):
        st.winding_resistance({})
    v = {"x": 10.0, "y": -5.0, "z": -5.0}
    assert st.mid_period_voltage(v, 0.2, 0.4) == abc_to_dq(10.0, -5.0, -5.0, 0.5 * (0.2 + 0.4))
    assert st.mid_period_voltage(v, 0.0, 0.0) == pytest.approx((10.0, 0.0), abs=1e-12)
