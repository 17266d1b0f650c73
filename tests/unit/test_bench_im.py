"""``rig bench --im``'s measurement (:func:`drive_rig.bench.im_composed_rate`): the fused and
the per-stage IM loop on a short piece of ``im_steady_state``, with the bag decimated as the
4000 s run's. No timing is asserted (the machine is shared); what is checked is what runs."""

import pytest

from drive_rig import scenarios
from drive_rig.bench import im_composed_rate


@pytest.mark.parametrize("fused", [True, False])
def test_im_composed_rate_runs_the_loop_it_names(fused):
    r = im_composed_rate(0.05, bag=True, fused=fused)
    assert r["loop"].startswith("fused") is fused and r["hand_over"] is None
    assert r["record_every"] == scenarios.make("im_steady_state").record_every == 500
    # 250 periods, every 500th recorded: t_0 of each periodic topic (14) + the status events
    assert 14 <= r["messages"] <= 20
    assert r["wall_s"] > 0 and r["us_per_period"] > 0
    assert r["wall_4000s_extrapolated_s"] == pytest.approx(r["wall_s"] * 4000 / 0.05)
    r0 = im_composed_rate(0.05, bag=False, fused=fused)
    assert r0["messages"] is None and r0["record_every"] is None
