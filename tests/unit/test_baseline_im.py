"""The PySINDy baseline's induction-machine library (drive_diagnosis.baseline.library_im).

On synthetic data from the rig's own IM with its deep-bar rotor (V/f at reduced flux with
load steps, nominal model a plain T circuit; tests/unit/test_diagnosis_im.py): the library
holds the documented generic terms and the T circuit's parameter directions, every column
finite; the baseline names the deep bar at both ends of its threshold grid; terms map to effects
as documented (an offset only from the zero sequence).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from drive_diagnosis.baseline import GRID, analyse_context, library_im, names_at, term_effect_im
from drive_diagnosis.equations import build
from drive_diagnosis.im_equations import IMNominal
from drive_diagnosis.signals import NominalModel

from test_diagnosis_im import _plant_run


@pytest.fixture(scope="module")
def ctx():
    spec, sig, _ = _plant_run()
    return build(sig, NominalModel(spec, IMNominal()))


def test_im_library_terms_and_directions(ctx):
    n = ctx.sig.n
    for eq in ("Ed", "Eq"):
        X, names = library_im(ctx, eq)
        assert X.shape == (n, len(names)) and np.all(np.isfinite(X))
        assert {"1", "i", "i_o", "di", "w*i_o", "t*i", "f^2*i", "f^2*i_o", "sign(i)"} <= set(names)
        assert [m for m in names if m.startswith("<")] == ["<dRs>", "<dL_l>", "<dLm>", "<dRr>"]
        # the directions are the refinement's regressors, not zeros
        for k, m in enumerate(names):
            if m.startswith("<"):
                assert np.std(X[ctx.eqs[eq].mask, k]) > 0, (eq, m)
    X, names = library_im(ctx, "M")
    assert {"sign(w)", "w", "acc", "f^2*i", "<dLm>", "<dRr>"} <= set(names)
    assert not any("th)" in m for m in names)          # no angle Fourier terms: no magnets
    assert np.all(np.isfinite(X))


def test_im_term_mapping():
    assert term_effect_im("Z", "1") == "current_sensor_offset"
    assert term_effect_im("E", "1") is None             # a rotating error in the flux frame
    assert term_effect_im("E", "f^2*i_o") == "deep_bar" and term_effect_im("M", "f^2*i") == "deep_bar"
    assert term_effect_im("E", "t*i") == "thermal_resistance"
    assert term_effect_im("E", "sign(i)") == "dead_time"
    assert term_effect_im("M", "sign(w)") == "coulomb_friction"
    assert term_effect_im("E", "<dRr>") is None and term_effect_im("M", "i") is None


def test_baseline_names_the_hidden_deep_bar(ctx):
    warnings.simplefilter("ignore")
    ends = (GRID[0], GRID[-1])                            # the grid's ends (fast)
    r = analyse_context(ctx, ends)
    assert set(r) == {str(th) for th in ends}
    for th in r:
        assert "deep_bar" in names_at(r, th, 0.05), th
