"""Seed 001 Fig. 9-24 on the full DC rig: the plant's flywheel switches the inertia
J_n -> 3 J_n -> J_n during a composed run of ``str_inertia_switch``; the identified inertia
is read back from the bag (``speed_estimate.z``) and judged against the plant's schedule."""

from __future__ import annotations

import pytest

from drive_core.errors import ParameterError
from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.composed import ComposedRun
from drive_rig.experiment import run_composed
from drive_rig.motion_analysis import plant_inertia

# a shortened schedule: 0.6 s per inertia level (the identifier's window is M T1 = 0.25 s)
SCHEDULE = {"t_up": 0.6, "t_down": 1.2, "duration": 1.8}


def _run(tmp_path, **params):
    sc = scenarios.make("str_inertia_switch", **SCHEDULE, **params)
    bag = tmp_path / f"switch-{len(list(tmp_path.iterdir()))}"
    run_composed(sc, bag)
    return sc, bag, analyse(sc, bag)


@pytest.mark.slow
def test_identified_inertia_follows_each_switch_and_the_gains_with_it(tmp_path):
    sc, bag, found = _run(tmp_path)
    seg = found["metrics"]["str_switch"]["segments"]
    J_n = found["metrics"]["str_switch"]["J_n"]
    assert [g["J_plant"] / J_n for g in seg] == pytest.approx([1.0, 3.0, 1.0])
    for g in seg[1:]:
        # the estimate is within 5 % of the new inertia 0.3 s after the switch and stays there
        assert g["t_within_5pc_after_switch"] < 0.3
        assert g["max_error_from_0p3s"] < 0.05
        assert g["t_half_after_switch"] < 0.25
    # self-tuned: the 3 J_n plant steps like the J_n plant (a few rad/s of encoder resolution)
    assert abs(seg[1]["overshoot"]) < 3.0 and abs(seg[2]["overshoot"]) < 3.0
    assert (bag.parent / (bag.name + ".inertia.png")).stat().st_size > 10_000

    _, _, fixed = _run(tmp_path, identify=False)
    fseg = fixed["metrics"]["str_switch"]["segments"]
    # fixed nominal gains: the 3 J_n plant overshoots the 100 -> 200 rad/s step
    assert fseg[1]["overshoot"] > 10.0 and fseg[1]["overshoot"] > 5 * abs(seg[1]["overshoot"])
    assert abs(fseg[2]["overshoot"]) < 3.0


def test_scenario_schedule_is_the_plants_and_not_fused():
    sc = scenarios.make("str_inertia_switch", **SCHEDULE)
    J_n = sc.analysis["str_switch"]["J_n"]
    J = plant_inertia(sc, [0.0, 0.5999, 0.6, 1.1999, 1.2, 1.7])
    assert list(J / J_n) == pytest.approx([1, 1, 3, 3, 1, 1])
    run = ComposedRun(sc.stages())
    assert not run.fused
    with pytest.raises(ParameterError, match="t_up < t_down"):
        scenarios.make("str_inertia_switch", t_up=1.0, t_down=0.5)
    with pytest.raises(ParameterError, match="J_extra_coupling"):
        scenarios.make("str_inertia_switch", coupling="slip").stages()
