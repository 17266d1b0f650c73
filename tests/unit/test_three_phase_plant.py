"""The three-phase plant base (drive_plant.three_phase_plant) under the IM and PMSM plants."""

import dataclasses

import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_plant import im_plant, pmsm_plant
from drive_plant.im_plant import IMDrivePlant, IMMeasurement
from drive_plant.pmsm_plant import PMSMDrivePlant, PMSMMeasurement
from drive_plant.three_phase_plant import (ThreePhaseDrivePlant, ThreePhaseInverter,
                                           ThreePhaseMeasurement, checked_command)

IM = load_machine("aeg_eam90sy4")
PM = load_machine("grcar_pmac")
DT = 2e-4


@pytest.mark.parametrize("cls, spec, other, who, kind", [
    (IMDrivePlant, IM, PM, "im_plant", "an 'induction'"),
    (PMSMDrivePlant, PM, IM, "pmsm_plant", "a 'pmsm'"),
])
def test_checks_name_the_plant_and_the_parameter(cls, spec, other, who, kind):
    cases = [((other, DT), {}, f"{who}: needs {kind} machine, got '{other.machine}'"),
             (("x", DT), {}, f"{who}: spec must be a MachineSpec, got str"),
             ((spec, 0.0), {}, f"{who}: dt must be a finite number > 0 s, got 0.0"),
             ((spec, 1e-10), {}, f"{who}: dt must be at least 1 ns, got 1e-10 s"),
             ((spec, DT), {"substeps": 0}, f"{who}: substeps must be an integer >= 1, got 0"),
             ((spec, DT), {"seed": True}, f"{who}: seed must be a non-negative integer, got True"),
             ((spec, DT), {"omega0": float("nan")}, f"{who}: omega0 must be a finite number, got nan")]
    for args, kw, msg in cases:
        with pytest.raises(ParameterError) as e:
            cls(*args, **kw)
        assert str(e.value) == msg


def test_both_plants_share_the_construction_and_the_samples():
    im, pm = IMDrivePlant(IM, DT, seed=4), PMSMDrivePlant(PM, DT, seed=4)
    for plant, cls, T_rotor in ((im, IMMeasurement, "T_rotor"), (pm, PMSMMeasurement, "T_magnet")):
        assert isinstance(plant, ThreePhaseDrivePlant) and isinstance(plant.inverter, ThreePhaseInverter)
        assert plant.dt_ns == 200_000 and plant.t_ns == 0 and plant._v_abc == (0.0, 0.0, 0.0)
        assert all(a.rng is plant.rng for a in plant.adcs) and plant.encoder.dt == plant.dt
        m = plant.measure()
        assert type(m) is cls and isinstance(m, ThreePhaseMeasurement)
        assert [f.name for f in dataclasses.fields(m)][-2:] == ["T_stator", T_rotor]
        assert (m.T_stator, getattr(m, T_rotor)) == plant.temperatures()
        assert plant.measure() == m                      # sampled once per period
    assert im.inverter.overmodulation and not pm.inverter.overmodulation
    assert im.substeps >= 1 and pm.substeps is None      # IM: its default; PMSM: per period
    # the names the inverter and the command check had in im_plant still work
    assert im_plant.ThreePhaseInverter is ThreePhaseInverter
    assert im_plant.checked_command is checked_command
    assert pmsm_plant.PMSMMeasurement.__mro__[1] is ThreePhaseMeasurement


def test_the_checked_command_refuses_by_name():
    for plant, who in ((IMDrivePlant(IM, DT), "im_plant.step"), (PMSMDrivePlant(PM, DT), "pmsm_plant.step")):
        plant.load.T_cmd = 1.5
        v, T, enable, msg = plant._command((1.0, float("inf"), 0.0), float("nan"), True)
        assert v[0] == 1.0 and T == 1.5 and not enable
        assert msg.startswith("refused non-finite v_abc_ref = (1.0, inf, 0.0) V and T_load_cmd = nan N m at t = 0 ns")
        with pytest.raises(InputError, match=rf"^{who}: v_abc_ref must be three numbers"):
            plant._command((1.0, 2.0), 0.0, True)
        with pytest.raises(InputError, match=rf"^{who}: T_load_cmd: must be a number"):
            plant._command((1.0, 2.0, 3.0), "x", True)
