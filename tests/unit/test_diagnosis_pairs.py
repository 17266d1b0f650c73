"""drive_diagnosis.fit: two effects added together when neither pays alone (Selector._best_pair).

The mechanical equation ``M`` of a synthetic drive whose speed rises slowly away from rest
and falls fast through it, the fast parts not used (as the rest band is not): on the used
samples the acceleration follows the sign of speed, so a nominal inertia 3 % off
(``dJ domega/dt``) and a small Coulomb friction of the opposite sign (``dT_c sg(omega)``)
cancel in part. The greedy single step then names nothing (each regressor alone leaves the
other's share in the residual); the pair step names both with their sizes, and does not
name anything on noise alone. The recordings of the induction rig where this happens are
in docs/diagnosis.md (induction machine, "two effects together").
"""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.machines import load_machine
from drive_diagnosis import effects as fx
from drive_diagnosis.bench import MACHINE_FILES
from drive_diagnosis.equations import Context, Equation
from drive_diagnosis.fit import Selector
from drive_diagnosis.signals import DriveSignals, NominalModel

DT = 2e-4
F_CUT = 30.0          # [Hz] the IM's mechanical band
NOISE = 3e-5          # [N m] rms of the equation error in the band


def _context(dJ: float, dT_c: float, seed: int) -> Context:
    """``M`` residual ``y = dJ acc + dT_c sg(omega) + noise`` on the trajectory above."""
    spec = load_machine(MACHINE_FILES["dc"])
    t = np.arange(0.0, 2.0, DT)
    ph = (2.0 * t) % 1.0                                       # 0.5 s per direction
    s = np.where(np.floor(2.0 * t).astype(int) % 2 == 0, 1.0, -1.0)
    rising = ph < 0.8
    mag = np.where(rising, 5.0 + 60.0 * ph / 0.8 + 0.8 * np.sin(2 * np.pi * 9.0 * t),
                   65.0 * (1.0 - (ph - 0.8) / 0.2))
    w = s * mag                                                # [rad/s]
    acc = np.gradient(w, DT)                                   # [rad/s^2], 150 on the rising parts
    sig = DriveSignals("dc", t, DT, np.cumsum(w) * DT, w, True)
    ctx = Context(sig, NominalModel(spec))
    ctx.a.update(acc=acc, w_s=w, w_c=w)
    rng = np.random.default_rng(seed)
    # white noise whose share in the band (2 F_CUT DT of its variance) has the rms NOISE
    y = dJ * acc + dT_c * np.sign(w) + NOISE / np.sqrt(2 * F_CUT * DT) * rng.standard_normal(len(t))
    mask = rising & (np.abs(w) > 10.0)
    mask[:400] = mask[-400:] = False
    eq = Equation("M", y, "N m", "theta_m", 2, spec.parameters.J, "dJ", mask, F_CUT)
    eq.yf = eq.filt(y, DT)
    ctx.eqs["M"] = eq
    return ctx


def _select(ctx: Context, pairs: bool):
    sel = Selector(ctx)
    sel.pairs = pairs
    final, _, _, _ = sel.select([fx.Inertia(), fx.Coulomb()])
    return {d.effect.key: float(th[0]) for d, th in zip(final.designs, final.theta)}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cancelling_pair_is_named_together_with_its_sizes(seed):
    J = load_machine(MACHINE_FILES["dc"]).parameters.J
    dJ = 0.03 * J
    dT_c = -0.93 * dJ * 150.0           # 93 % of dJ acc on the rising parts, opposite sign
    ctx = _context(dJ, dT_c, seed)
    assert _select(ctx, pairs=False) == {}, "the single steps alone must miss the cancelling pair"
    found = _select(ctx, pairs=True)
    assert set(found) == {"inertia_error", "coulomb_friction"}
    assert found["inertia_error"] == pytest.approx(dJ, rel=0.15)
    assert found["coulomb_friction"] == pytest.approx(dT_c, rel=0.15)


@pytest.mark.parametrize("seed", range(4))
def test_pair_step_names_nothing_on_noise(seed):
    assert _select(_context(0.0, 0.0, seed), pairs=True) == {}


def test_pair_step_is_the_induction_machines_only():
    assert Selector(_context(0.0, 0.0, 0)).pairs is False
