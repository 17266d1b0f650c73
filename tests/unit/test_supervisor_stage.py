"""The supervisor stage on DC and three-phase machines: which current the meter sees."""

import math

import pytest

from drive_core.machines import load_machine, rated_current_amplitude
from drive_protection.supervisor_stage import SupervisorStage, current_magnitude


def test_rated_current_amplitude_per_machine_kind():
    assert rated_current_amplitude(load_machine("festo_emms_as_70")) == pytest.approx(2.870)
    assert rated_current_amplitude(load_machine("aeg_eam90sy4")) == pytest.approx(2.5 * math.sqrt(2))
    assert rated_current_amplitude(load_machine("grcar_pmac")) == pytest.approx(16.545)


def test_three_phase_magnitude_is_the_dq_amplitude():
    amp, th = 3.0, 0.7
    abc = {"x": amp * math.cos(th), "y": amp * math.cos(th - 2 * math.pi / 3),
           "z": amp * math.cos(th + 2 * math.pi / 3)}
    assert current_magnitude(abc, True) == pytest.approx(amp)
    assert current_magnitude({"x": -2.0, "y": 0.0, "z": 0.0}, False) == -2.0


def _run(stage, currents, n, omega=10.0):
    out = None
    for k in range(n):
        out = stage.step(k, k * stage.dt_ns, {"phase_currents": currents,
                                              "shaft": {"velocity": omega}})
    return out


def test_meter_trips_on_the_three_phase_amplitude_not_on_phase_a():
    st = SupervisorStage({"machine": "aeg_eam90sy4", "dt": 1e-3})
    I_r = rated_current_amplitude(st.spec)
    amp = 1.8 * I_r
    t_trip = st.core_config.E_threshold / (amp ** 2 - I_r ** 2)
    # phase a at its zero crossing: its own value (0) would never trip the meter
    abc = {"x": 0.0, "y": amp * math.cos(-math.pi / 2 - 2 * math.pi / 3),
           "z": amp * math.cos(-math.pi / 2 + 2 * math.pi / 3)}
    before = _run(st, abc, int(0.9 * t_trip / 1e-3))
    assert before["protection_limits"]["x"] > I_r * 1.001
    after = _run(st, abc, int(0.2 * t_trip / 1e-3) + 2)
    assert after["protection_limits"]["x"] == pytest.approx(I_r)
