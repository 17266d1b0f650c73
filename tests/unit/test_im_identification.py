"""The IM self-commissioning (seed 001 §9.2.2, Fig. 9-8) as a rig experiment: the
``im_identification`` stage in the controller's place drives the whole IM plant stage
(inverter with dead time, deep-bar rotor, ADC noise, encoder) through ``voltage_command``
and reads ``phase_currents``/``phase_voltages``/``shaft``; the result is read back from the
bag (``im_identification``) and judged against the machine file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_control.identification_stage import IdentificationStage
from drive_core.errors import ParameterError
from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.bagio import read_bag
from drive_rig.composed import ComposedRun
from drive_rig.experiment import run_composed

#: the sequence shortened as far as it allows (3 periods per AC test, shorter waits; it
#: ends after 2.23 s, the V/f stop ramp after 2.48 s)
FAST = {"repeats": 3, "t_ramp": 0.25, "t_settle_noload": 0.3, "t_settle_locked": 0.3,
        "dc_tolerance": 4e-3, "t_dc_check": 0.04, "t_dc_record": 0.02}
DT = round(1e9 / (50 * 167)) * 1e-9


@pytest.mark.slow
def test_composed_commissioning_identifies_the_machine_file(tmp_path):
    sc = scenarios.make("im_identification", duration=2.6, **FAST)
    assert not ComposedRun(sc.stages()).fused
    run_composed(sc, tmp_path / "ident")
    found = analyse(sc, tmp_path / "ident")
    assert found["ok"], found["lines"]
    m = found["metrics"]["im_identification"]
    # dead time 2 us + 1 V on, 5 mA noise: every parameter within 0.5 % of the machine file
    assert max(abs(e) for e in m["error"].values()) < 5e-3, m["error"]
    # the textbook shortcut (magnetising branch ignored at standstill) is ~11 % low on Rr
    assert -0.13 < m["error_classical"]["Rr"] < -0.09
    assert m["omega_m_lr_max"] == 0.0          # the single-phase field never turned the rotor
    assert 0.0 < m["slip_nl"] < 2e-3           # free shaft: friction slip only
    assert m["f_test"] == pytest.approx(1.0 / (167 * DT), rel=1e-12)
    assert m["t_done"] < sc.duration
    assert "| Rr [ohm] |" in found["table"]
    # afterwards the stage ramps V/f back down: the motor is near standstill, and the current
    # stays below what the ramp up drew (dropping the voltage at once peaks at 9.4 A)
    rec = read_bag(tmp_path / "ident")
    shaft, i = rec.topic("shaft"), rec.topic("phase_currents")
    assert shaft.velocity[-1] < 0.15 * m["omega_m_nl"]
    after = i.t > m["t_done"]
    assert np.max(np.abs(i.x[after])) < np.max(np.abs(i.x[~after]))


def _inputs(i=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), theta=0.0, enable=1.0):
    return {"phase_currents": dict(zip("xyz", i)), "phase_voltages": dict(zip("xyz", v)),
            "shaft": {"position": theta, "velocity": 0.0, "effort": None},
            "protection_limits": {"x": 10.0, "y": enable, "z": 0.0}}


def test_stage_starts_with_the_dc_test_and_reports_it():
    st = IdentificationStage({"dt": DT})
    out = st.step(0, 0, _inputs())
    v = out["voltage_command"]
    # v_beta = 20 V on the pair b-c, phase a open
    assert v["x"] == 0.0 and v["y"] == pytest.approx(0.5 * math.sqrt(3) * 20.0) and v["z"] == -v["y"]
    status = out["im_identification"]["status"][0]
    assert status["level"] == 0 and status["values"]["phase"] == "dc1" and "DC" in status["message"]
    assert "im_identification" not in st.step(1, st.dt_ns, _inputs())   # only on a change


def test_blocked_gates_or_lost_measurements_abort_with_an_error():
    st = IdentificationStage({"dt": DT})
    st.step(0, 0, _inputs())
    out = st.step(1, st.dt_ns, _inputs(enable=0.0))
    s = out["im_identification"]["status"][0]
    assert s["level"] == 2 and s["values"]["phase"] == "aborted" and "supervisor" in s["message"]
    assert out["voltage_command"] == {"x": 0.0, "y": 0.0, "z": 0.0}
    assert st.step(2, 2 * st.dt_ns, _inputs())["voltage_command"]["y"] == 0.0   # stays off
    st2 = IdentificationStage({"dt": DT})
    out = st2.step(0, 0, _inputs(i=(0.0, math.nan, 0.0)))
    assert out["im_identification"]["status"][0]["level"] == 2 and "finite" in st2.aborted


def test_stage_refuses_bad_configuration():
    with pytest.raises(ParameterError, match="use dt = 1/\\(f_test n_per_period\\)"):
        IdentificationStage({"dt": 1e-4})
    with pytest.raises(ParameterError, match="unknown setting"):
        IdentificationStage({"dt": DT, "settings": '{"repeat": 3}'})
    with pytest.raises(ParameterError, match="induction"):
        IdentificationStage({"dt": DT, "machine": "festo_emms_as_70"})
    with pytest.raises(ParameterError, match="repeats"):
        IdentificationStage({"dt": DT, "settings": '{"repeats": 0}'})
