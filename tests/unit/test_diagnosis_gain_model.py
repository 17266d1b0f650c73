"""The updated machine file of a named current-sensor gain (DC, PMSM) is the plant's truth.

A current-sensor gain is read from the back-EMF constant seen in the voltages against the
torque constant seen in the motion; the refinement's R and L are then those seen through the
sensor (R / g). The machine file ``rig diagnose`` writes carries the gain and the winding's
own R, L (g times those); diagnosed against that file, the same recording (its currents
through the file's sensor calibration) has nothing missing.
"""

from __future__ import annotations

import pytest

from drive_core.machines import load_machine

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_updated_model_of_a_gain_is_the_truth_and_complete(tmp_path, kind):
    from drive_diagnosis import bench, diagnose

    machine = bench.MACHINE_FILES[kind]
    P = load_machine(machine).parameters
    gain = 1.04
    if kind == "dc":
        nominal = {"R": 1.02 * P.R, "L": 0.98 * P.L, "Ke": 1.02 * P.Ke, "Kt": 1.02 * P.Kt}
        windings = ("R", "L")
    else:
        nominal = {"R": 1.02 * P.R, "Ld": 0.98 * P.Ld, "Lq": 0.98 * P.Lq, "psi_pm": 1.02 * P.psi_pm}
        windings = ("R", "Lq")     # Ld: hardly excited under i_d = 0 control
    case = {"index": 1, "kind": kind, "machine": machine, "hidden": ["current_sensor_gain"],
            "sizes": {}, "nominal_overrides": {"parameters": nominal},
            "truth_overrides": {"sensors": {"current_gain": gain}}, "extras": {}, "voltages": True,
            "seed": 4}
    bag = bench.generate(case, tmp_path, 1.0)
    d = diagnose(bag, json_out=tmp_path / "d.json")
    names = {e["name"] for e in d.effects}
    assert "current_sensor_gain" in names, names
    m = load_machine(tmp_path / "d.model.yaml")
    assert m.sensors.current_gain == pytest.approx(gain, abs=0.004)
    for k in windings:
        assert getattr(m.parameters, k) == pytest.approx(getattr(P, k), rel=0.03), k
    again = diagnose(bag, model=tmp_path / "d.model.yaml")
    assert [e["name"] for e in again.effects] == []
