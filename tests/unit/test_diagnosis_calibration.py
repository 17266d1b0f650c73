"""The nominal model's current-sensor calibration in the diagnoser's input (signals.prepare).

The plant's ADC reads ``gain i + offset`` (drive_plant.sensors); a machine file that carries
a sensor error (an updated model written by ``rig diagnose`` with a fitted gain or offset)
makes the diagnoser take ``(reading - offset) / gain`` as the current, on every machine.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from drive_core.machines import dump_machine, load_machine
from drive_diagnosis.signals import load_recording, nominal_model, prepare


def _recording(tmp_path, machine: str, gain: float, offset: float):
    t = np.arange(0.0, 0.3, 1e-4)
    ia = 2.0 * np.sin(2 * np.pi * 7 * t)
    cols = {"t": t, "ia": ia, "omega_m": 10 + 0 * t, "theta_m": 10 * t, "torque_load_cmd": 0 * t}
    if machine != "festo_emms_as_70":
        cols["ib"] = 2.0 * np.sin(2 * np.pi * 7 * t - 2 * np.pi / 3)
        cols["ic"] = -cols["ia"] - cols["ib"]
    p = tmp_path / f"{machine}.csv"
    keys = list(cols)
    np.savetxt(p, np.stack([cols[k] for k in keys], 1), delimiter=",", header=",".join(keys), comments="")
    m = yaml.safe_load(dump_machine(load_machine(machine)))
    m.setdefault("sensors", {}).update(current_gain=gain, current_offset=offset)
    (tmp_path / f"{machine}.yaml").write_text(yaml.safe_dump(m))
    return p, cols


@pytest.mark.parametrize("machine", ["festo_emms_as_70", "grcar_pmac", "aeg_eam90sy4"])
def test_currents_pass_the_nominal_sensor_calibration(tmp_path, machine):
    gain, offset = 1.03, 0.05
    path, cols = _recording(tmp_path, machine, gain, offset)
    rec = load_recording(path)
    sig = prepare(rec, nominal_model(rec, None))
    if machine == "festo_emms_as_70":
        np.testing.assert_allclose(sig.i_a, (cols["ia"] - offset) / gain, atol=1e-9)
    else:
        for k, c in enumerate(("ia", "ib", "ic")):
            np.testing.assert_allclose(sig.i_abc[:, k], (cols[c] - offset) / gain, atol=1e-9)
