"""Lockstep stage of the PMSM drive plant of seed 003 (the rig's master clock).

Turns the period's flat inputs (voltage command ``x, y, z = va*, vb*, vc*``, load-torque
command, protection limits) into a call of :meth:`drive_plant.pmsm_plant.PMSMDrivePlant.step`,
and turns the plant's measurements into the contract's flat output values: phase currents
``x, y, z = ia, ib, ic``, applied phase-to-neutral voltages, shaft (no torque sensor: effort
empty), the stator temperature and, on ``temperature_rotor``, the **magnet** temperature (the
PMSM's rotor node is its magnets). No transport here. The counterpart of
:class:`drive_plant.im_plant_stage.IMPlantStage`.

Non-ideal effects: the thermal model is always on; ``harmonics`` and ``cogging`` switch the
6th/12th flux harmonics and the cogging torque of
:data:`drive_core.pmsm_params.GRCAR_PMAC_EXTRAS` (the rig's values for the Grčar machine,
docs/pmsm.md) on or off. They are applied to whichever PMSM ``machine`` names (cogging
needs its ``Ns``).

``extras`` overlays sections of :class:`drive_core.pmsm_params.PMSMExtras` (JSON/YAML text,
``{"cogging": {"a1": 0.1}, "saturation": {"i_sat_q": 20.0}}``) on the extras the two switches
leave, key by key within a section (``flux_emf`` replaces ``flux``), validated by
:meth:`~drive_core.pmsm_params.PMSMExtras.with_overrides` (a bad key or value raises a
``ParameterError`` naming ``plant.extras.<section>.<key>``): the sized effects of a truth
plant, as ``machine_overrides`` sizes its contract parameters. Applied before
``thermal_speedup``.

``torque_sensor`` puts an in-line torque transducer on the motor shaft (not in the paper's
rig, which has none; the rig's check of the torque estimate): ``shaft.effort`` = the
air-gap torque ``t_e + t_c`` [N m] sampled at ``t_{k+1}`` (ideal sensor, no noise); without it
``effort`` is empty.

``thermal_speedup`` divides both heat capacities of the thermal model (stator, magnets) by
the given factor, so a heating run of ``N x`` the simulated time is compressed into it (the
temperatures follow the same curve against ``speedup x t``; the electrical and mechanical
dynamics are unchanged). Used for seed 001's hour-scale torque-constant drift (Fig. 9-6).

``J_extra_profile``/``J_extra_coupling``: a flywheel coupled by a schedule, as on the DC plant
(:class:`~drive_plant.load_machine.FlywheelCoupling`; seed 001 Fig. 9-24 on the PMSM).
"""

from __future__ import annotations

import dataclasses
import math

from drive_core.errors import ParameterError
from drive_core.machines import load_machine_with_overrides
from drive_core.pmsm_params import CoggingParams, FluxHarmonics, grcar_pmac_extras
from drive_core.stage import ParamSpec

from .pmsm_plant import PMSMDrivePlant
from .plant_stage import FLYWHEEL_PARAMS, DrivePlantStage, plant_params, three_phase_outputs


def truth_extras(c: dict):
    """The PMSM plant stage's machine extras from its (resolved) configuration ``c``: the
    Grcar PMAC's (seed 003) with the ``harmonics``/``cogging`` switches, the ``extras``
    overrides and ``thermal_speedup`` applied. Analyses that need the truth plant's drag or
    heating take it from here, so they follow what the plant ran with."""
    extras = grcar_pmac_extras()
    if not c["harmonics"]:
        extras = extras.replace(flux=FluxHarmonics())
    if not c["cogging"]:
        extras = extras.replace(cogging=CoggingParams())
    extras = extras.with_overrides(c["extras"], "plant.extras")
    k = c["thermal_speedup"]
    if not (math.isfinite(k) and k >= 1.0):
        raise ParameterError(f"plant.thermal_speedup: must be a finite number >= 1, got {k!r}")
    if k != 1.0:
        th = extras.thermal
        extras = extras.replace(thermal=dataclasses.replace(th, C_s=th.C_s / k, C_r=th.C_r / k))
    return extras


class PMSMPlantStage(DrivePlantStage):
    """PMSM + inverter + thermal + sensors + DC load machine; publishes ``t_{k+1}`` after step ``k``."""

    phases = 3
    PARAMS = plant_params("grcar_pmac",
        ParamSpec("harmonics", True, "6th/12th flux-linkage harmonics (GRCAR_PMAC_EXTRAS)"),
        ParamSpec("cogging", True, "cogging torque (GRCAR_PMAC_EXTRAS)"),
        ParamSpec("torque_sensor", False, "publish the air-gap torque t_e + t_c in shaft.effort [N m]"),
        ParamSpec("extras", "", "JSON/YAML sections of drive_core.pmsm_params.PMSMExtras (flux, flux_emf, "
                                "cogging, thermal, saturation) overlaid on the switched extras (the truth plant)"),
        ParamSpec("thermal_speedup", 1.0, "divide the heat capacities C_s, C_r by this factor (>= 1): "
                                          "accelerated heating"),
        *FLYWHEEL_PARAMS,
    )
    OUTPUTS = ("clock", "phase_currents", "phase_voltages", "shaft",
               "temperature_stator", "temperature_rotor")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        extras = truth_extras(c)
        self.extras = extras
        self.plant = PMSMDrivePlant(self.spec, self.dt, seed=c["seed"],
                                    substeps=c["substeps"] or None, omega0=c["omega0"],
                                    extras=extras, J_extra_profile=c["J_extra_profile"] or None,
                                    J_extra_coupling=c["J_extra_coupling"])

    def _outputs(self) -> dict:
        m = self.plant.measure()
        out = three_phase_outputs(m, m.T_magnet)
        if self.config["torque_sensor"]:
            out["shaft"]["effort"] = self.plant.motor.shaft_torque()
        return out

    def describe(self):
        d = super().describe()
        d["extras"] = self.extras.to_mapping()
        d["temperature_rotor"] = "magnet temperature [degC]"
        return d
