"""The deep-bar rotor's bar shares as a public parameter of the IM plant stage
(``deep_bar_params``, DeepBarRotorParams), and the benchmark's draw of them.

* default: the plant's rotor is exactly the default DeepBarRotorParams (the compiled
  period's parameter vector bit for bit), so every existing run is unchanged;
* set: the shares reach the compiled period's vector and change the rotor resistance the
  plant runs with at a slip frequency by ``Rr_ref share_R g_R(f)`` (seed 000 §III.B);
* bad input is refused with an error naming the parameter;
* the benchmark draws the shares from its seed within the size range, hands them to the truth
  plant and scores the recovered share against the drawn one.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from drive_core.errors import RigError
from drive_core.im_params import DeepBarRotorParams
from drive_plant.deep_bar import DeepBarRotor
from drive_plant.im_plant_stage import IMPlantStage

DT = 2.0e-4


def test_default_shares_are_the_plants_default_bit_for_bit():
    st = IMPlantStage({"dt": DT, "use_protection": False, "use_load": False})
    pl = st.plant
    assert pl.deep_bar.rotor == DeepBarRotorParams()
    P = st.spec.parameters
    ref = DeepBarRotor(P.Rr, P.Llr, rotor=DeepBarRotorParams(), alpha=pl.deep_bar.alpha, T_ref=P.T_ref)
    assert np.array_equal(pl.dbp, ref.dbp)
    assert st.fused_params()["dbp"] is pl.dbp


def test_shares_reach_the_compiled_rotor_and_change_rr():
    sh = {"share_R": 0.4, "share_L": 0.3}
    st = IMPlantStage({"dt": DT, "use_protection": False, "use_load": False,
                       "deep_bar_params": json.dumps(sh)})
    d0 = IMPlantStage({"dt": DT, "use_protection": False, "use_load": False}).plant.deep_bar
    d = st.plant.deep_bar
    assert st.plant.dbp[5] == 0.4 and st.plant.dbp[6] == 0.3
    assert st.fused_params()["dbp"][5] == 0.4
    Rr = st.spec.parameters.Rr
    # at DC (and T_ref) both give the machine file's Rr; at 20 Hz the rise scales with share_R
    assert d(0.0)[0] == pytest.approx(Rr, rel=1e-12) and d0(0.0)[0] == pytest.approx(Rr, rel=1e-12)
    rise, rise0 = d(20.0)[0] / Rr - 1.0, d0(20.0)[0] / Rr - 1.0
    assert rise > 0.005 and rise == pytest.approx(rise0 * 0.4 / 0.75, rel=1e-9)


@pytest.mark.parametrize("text, match", [
    ('{"share_R": 1.2}', r"plant\.deep_bar_params\.share_R: must be <= 1"),
    ('{"share_R": 0}', r"plant\.deep_bar_params\.share_R"),
    ('{"share": 0.5}', r"plant\.deep_bar_params: unknown parameter\(s\) share"),
    ('[0.5]', r"plant\.deep_bar_params: must be a JSON mapping"),
])
def test_bad_shares_are_refused_naming_the_parameter(text, match):
    with pytest.raises(RigError, match=match):
        IMPlantStage({"dt": DT, "deep_bar_params": text})


def test_bench_draws_the_shares_and_scores_them():
    from drive_diagnosis.bench import SIZES, draw_case, magnitude_error, truth_im_plant
    rng = np.random.default_rng(11)
    drawn = []
    for i in range(200):
        c = draw_case(rng, i, ("induction",))
        if "deep_bar" in c["hidden"]:
            s = c["sizes"]["deep_bar"]
            lo, hi = SIZES["normal"]["deep_bar_R"]
            assert lo <= s["share_R"] <= hi
            cfg = truth_im_plant(c)
            assert cfg["deep_bar"] is True
            assert json.loads(cfg["deep_bar_params"]) == {"share_R": s["share_R"], "share_L": s["share_L"]}
            drawn.append(s["share_R"])
        else:
            assert "deep_bar_params" not in truth_im_plant(c)
    assert len(drawn) >= 5 and np.ptp(drawn) > 0.2          # drawn, not a constant
    t = {"share_R": 0.5}
    assert magnitude_error("deep_bar", t, {"share_R": 0.55}, "induction") == pytest.approx(0.1)
