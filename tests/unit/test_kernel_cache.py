"""numba cache staleness across kernel modules (drive_rig.fused.check_cache, kernel_graph)."""

import importlib
import sys

from drive_control import control_kernels as ck
from drive_control import irfoc_kernels as irk
from drive_core import profile_kernels as pk
from drive_estimators import load_torque_kernels as ok
from drive_plant import im_kernels as imk
from drive_plant import plant_kernels as plk
from drive_protection import protection_kernels as prk
from drive_rig import fused as fz
from drive_rig import fused_im as fi


def test_the_fused_loops_reach_every_kernel_module():
    im = fz.kernel_modules(fi.fused_im_steps)
    assert {imk, plk, irk, ck, prk, pk, fz, fi} <= im          # ck through irfoc_kernels
    assert ok not in im
    dc = fz.kernel_modules(fz.fused_steps)
    assert {plk, ck, ok, prk, pk, fz} <= dc and imk not in dc and irk not in dc
    # a stage kernel calling another module's kernels is covered too (the per-stage path)
    assert fz.kernel_modules(imk.im_plant_period) == {imk, plk}
    assert fz.kernel_modules(imk.ladder_bar) == {imk}
    order, deps = fz.kernel_graph(fi.fused_im_steps)
    assert order.index(plk.adc_sample) < order.index(imk.im_sample) < order.index(imk.im_plant_period) \
        < order.index(fi.fused_im_steps)                       # callees first


CALLEE = "import numba\n\n\n@numba.njit(cache=True)\ndef value():\n    return {v}\n"
CALLER = ("import numba\n\nimport kc_callee as cal\n\n\n@numba.njit(cache=True)\n"
          "def twice():\n    return 2.0 * cal.value()\n")


def _fresh(tmp_path, v=None):
    """Write the callee (when ``v`` is given) and import both modules afresh."""
    if v is not None:
        (tmp_path / "kc_callee.py").write_text(CALLEE.format(v=v))
    for name in ("kc_caller", "kc_callee"):
        sys.modules.pop(name, None)
    importlib.invalidate_caches()
    return importlib.import_module("kc_caller")


def test_a_changed_callee_module_refreshes_the_callers_cache(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "kc_caller.py").write_text(CALLER)
    try:
        m = _fresh(tmp_path, "1.0")
        assert fz.check_cache(m.twice) == [m.twice]          # no digest yet: flushed once
        assert m.twice() == 2.0                              # compiled and cached
        # the callee's file changes; numba alone keeps serving the caller's stale entry
        m = _fresh(tmp_path, "30.0")
        assert m.twice() == 2.0
        # loaded stale in this process: recompiled
        assert fz.check_cache(m.twice) == [m.twice] and m.twice() == 60.0
        # not yet loaded: the cache is flushed before the first call
        m = _fresh(tmp_path, "400.0")
        assert fz.check_cache(m.twice) == [m.twice] and m.twice() == 800.0
        # unchanged sources: the cached entry is used, nothing refreshed
        m = _fresh(tmp_path)
        assert fz.check_cache(m.twice) == [] and m.twice() == 800.0
        assert fz.check_cache(m.twice) == []                 # once per process
    finally:
        for name in ("kc_caller", "kc_callee"):
            sys.modules.pop(name, None)
