"""The fused composed run: the DC rig's whole lockstep loop in one compiled loop (the IM
rig's is :mod:`drive_rig.fused_im`, planned and dispatched here, sharing the supervisor
period, the cache check and the hand-over reasons).

:class:`drive_rig.composed.ComposedRun` dispatches here when every stage of the run provides
a compiled kernel (``FUSED_ROLE``, ``fused_params()``, ``fused_state()``,
``fused_restore()``): the DC plant, the DC controller (cascade, seed PID or open loop), the
supervisor (DC machine), the load-torque observer and the scenario. :func:`fused_steps`
executes the protocol of docs/architecture.md for periods ``k0 .. k1 - 1`` in the same
order as the per-stage run (the scenario one period ahead; supervisor, controller and
observer on the measurements of ``t_k``; the limits and the supervisor's voltage command
at lag 1; then the plant ``t_k -> t_{k+1}``) by calling the *same* kernels the stages call
(:mod:`drive_plant.plant_kernels`, :mod:`drive_control.control_kernels`,
:mod:`drive_estimators.load_torque_kernels`, :mod:`drive_protection.protection_kernels`,
:mod:`drive_core.profile_kernels`), so the samples are the per-stage run's, bit for bit.
Every output goes into preallocated arrays; :func:`run_fused` hands them to the sink in
the per-stage run's order, in chunks (progress reports between chunks).

Sensor noise: the chunk's standard normals are taken from the plant ADC's own generator
in its blocks (:meth:`drive_plant.sensors.CurrentADC.normals`), the sequence the per-stage
run draws.

Rare periods that need Python (a message naming a non-finite value, a latching trip) are
*handed over*: the compiled loop stops before the period, the stages get their state back
and the per-stage loop of :class:`~drive_rig.composed.ComposedRun` runs the rest of the
run. The wall-clock watchdog is not part of a composed run (nothing falls silent there).

Compilation: ``cache=True`` (once per machine); :func:`warm_up` compiles before timing.
numba checks only a kernel's own file, so :func:`check_cache` refreshes every kernel
reachable from the fused loops (theirs and the stages' kernels) whose code spans a module
that has changed (:func:`kernel_graph`).
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import sysconfig
import types
from pathlib import Path

import numba
import numpy as np
from numba.core.dispatcher import Dispatcher

from drive_control import control_kernels as ck
from drive_core import profile_kernels as pk
from drive_estimators import load_torque_kernels as ok
from drive_plant import plant_kernels as plk
from drive_protection import protection_kernels as prk

# rows of the output block: reactive outputs of period k, the scenario's for t_{k+1},
# the plant's at t_{k+1}
(O_VCMD, O_IREF, O_REF, O_TL, O_LX, O_LY, O_LZ, O_EMIT, O_LEVEL, O_KIND, O_ET, O_EW,
 O_PI, O_PV, O_PTH, O_PW) = range(16)
N_OUT = 16
# flags
(F_SUP, F_OBS, F_PLANT_PROT, F_PLANT_LOAD, F_CTRL_PROT, F_PASSIVE, F_KIND, F_NAN) = range(8)
# carry: scenario outputs for t_k, lagged voltage command and limits of t_{k-1}
(C_REF, C_TL, C_VCMD, C_HAS_VCMD, C_LX, C_LY, C_LZ, C_HAS_LIM) = range(8)
# why the compiled loop stopped
DONE, HAND_CONTROLLER, HAND_OBSERVER, HAND_SUPERVISOR, HAND_PLANT = range(5)
HAND_REASONS = {HAND_CONTROLLER: "controller input or output not finite",
                HAND_OBSERVER: "observer input not finite",
                HAND_SUPERVISOR: "supervisor latched a trip",
                HAND_PLANT: "plant refuses a non-finite command"}

# the stage methods the compiled loop reproduces (a subclass overriding one has no kernel)
_MIRRORED = ("step", "initial_outputs", "active_inputs", "missing", "_outputs", "_at")
CHUNK = 16384

_jit = numba.njit(cache=True, error_model="numpy")


@_jit
def supervisor_period(sx, sxn, sp, i_m, i_abs, w_m, v_cmd, has_v_cmd, t_ns):
    """The supervisor stage's period on the measurements of ``t_k`` (latching checks, the
    energy meter on ``i_abs``, the decision, the status rule; :mod:`drive_protection.
    protection_kernels`): the new state into ``sxn``. Returns ``(latched, i_limit, enable,
    meter_fraction, emit_status, level, kind)``; ``latched``: the period must be handed over."""
    latch = prk.supervisor_checks(prk.TRIP_NONE, i_m, w_m, v_cmd, has_v_cmd, sp[8])
    if latch != prk.TRIP_NONE:
        return True, 0.0, 0.0, 0.0, False, 0, 0
    E, mt, lx, en_s, lz, level, okind = prk.supervisor_decide(
        0, sx[0], sx[1] != 0.0, i_abs, sp[0], sp[1], sp[2], sp[3], sp[4], sp[5], sp[6], sp[7])
    ly = 1.0 if en_s else 0.0
    code = prk.TRIP_METER if okind == prk.OUT_METER else prk.TRIP_NONE
    sxn[0] = E
    sxn[1] = 1.0 if mt else 0.0
    emit = prk.status_due(level, code, int(sx[2]), int(sx[3]), t_ns, int(sx[4]))
    if emit:
        sxn[2] = level
        sxn[3] = code
        sxn[4] = t_ns + sp[9]
    sxn[5] = t_ns
    sxn[6] = i_m
    sxn[7] = w_m
    return False, lx, ly, lz, emit, level, okind


@_jit
def fused_steps(k0, k1, n, dt_ns, fl,
                pm, pp, pa, pe, hist, ring, px, noise,
                cp, cx, vk, vprm, vts, vvs,
                sp, sx, po, ox,
                s1k, s1p, s1t, s1v, s2k, s2p, s2t, s2v, s3k, s3p, s3t, s3v,
                carry, out):
    """Periods ``k0 .. k1 - 1`` of the DC rig (module docstring); state arrays in place.

    Returns ``(k, why)``: the first period not done and :data:`DONE` or the hand-over
    reason (that period is then left untouched for the per-stage loop).
    """
    cxn = cx.copy()
    oxn = ox.copy()
    sxn = sx.copy()
    kind = fl[F_KIND]
    V_dc = cp[1]
    dt_c = cp[0]
    for k in range(k0, k1):
        j = k - k0
        t_ns = k * dt_ns
        t = t_ns * 1e-9
        i_m = px[7]
        w_m = px[9]
        # ---- controller (limits of t_{k-1})
        i_max = cp[2]
        en = True
        if fl[F_CTRL_PROT] != 0 and carry[C_HAS_LIM] != 0.0:
            i_max = carry[C_LX]
            en = carry[C_LY] >= 0.5
        cxn[:] = cx
        fault = False
        if not en:
            if cx[7] != 0.0:
                cxn[0:7] = 0.0       # core.reset(): no wind-up while the gates are blocked
            cxn[7] = 0.0
            v = 0.0
            i_ref = 0.0
        else:
            cxn[7] = 1.0
            i_ref = math.nan
            v = 0.0
            if kind == ck.KIND_OPEN_LOOP:
                vc = pk.profile_value(vk, vprm, vts, vvs, t)
                if math.isfinite(vc) and 0.0 < V_dc < math.inf:
                    v = ck.open_loop_step(vc, V_dc)
                else:
                    fault = True
            elif not (math.isfinite(carry[C_REF]) and math.isfinite(w_m) and math.isfinite(i_m)
                      and 0.0 <= i_max < math.inf and 0.0 < V_dc < math.inf):
                fault = True
            elif kind == ck.KIND_CASCADE:
                v, i_ref, I_w, u_w, I_i, u_i, u, sat = ck.cascade_step(
                    carry[C_REF], w_m, i_m, i_max, V_dc, dt_c, cp[4], cp[5],
                    cp[6], cp[7], cp[8] != 0.0, cp[9], cx[0], cp[10], cp[11], cp[12] != 0.0, cp[13],
                    cx[3])
                if math.isfinite(u_w) and math.isfinite(u_i):
                    cxn[0] = I_w
                    cxn[1] = u_w
                    cxn[2] = i_ref
                    cxn[3] = I_i
                    cxn[4] = u_i
                    cxn[5] = u
                    cxn[6] = 1.0 if sat else 0.0
                else:
                    fault = True
            else:
                v, integral, x_lp, started, u_unsat, d = ck.pid_speed_step(
                    carry[C_REF], w_m, V_dc, dt_c, cp[10] != 0.0, cp[4], cp[5], cp[6], cp[7],
                    cp[8] != 0.0, cp[9], cx[0], cx[3], cx[4] != 0.0)
                if math.isfinite(u_unsat):
                    cxn[0] = integral
                    cxn[1] = u_unsat
                    cxn[2] = v
                    cxn[3] = x_lp
                    cxn[4] = 1.0 if started else 0.0
                    cxn[5] = d
                else:
                    fault = True
        if fault:
            return k, HAND_CONTROLLER
        if fl[F_NAN] != 0 and t_ns >= cp[3]:
            v = math.nan
        # ---- observer
        if fl[F_OBS] != 0:
            if not (math.isfinite(i_m) and math.isfinite(w_m)):
                return k, HAND_OBSERVER
            oxn[0], oxn[1], oxn[2], oxn[3], st = ok.observer_step(
                ox[0], ox[1], ox[2], ox[3], ox[4] != 0.0, i_m, w_m, po)
            oxn[4] = 1.0 if st else 0.0
        # ---- supervisor (voltage command of t_{k-1})
        lx = ly = lz = 0.0
        if fl[F_SUP] != 0:
            latched, lx, ly, lz, emit, level, okind = supervisor_period(
                sx, sxn, sp, i_m, abs(i_m), w_m, carry[C_VCMD], carry[C_HAS_VCMD] != 0.0, t_ns)
            if latched:
                return k, HAND_SUPERVISOR
            out[O_EMIT, j] = 1.0 if emit else 0.0
            out[O_LEVEL, j] = level
            out[O_KIND, j] = okind
        # ---- plant inputs (refusal is handed over)
        T_load = carry[C_TL] if fl[F_PLANT_LOAD] != 0 else 0.0
        if k < n and not (math.isfinite(v) and math.isfinite(T_load)):
            return k, HAND_PLANT
        # ---- commit period k's reactive stages
        cx[:] = cxn
        ox[:] = oxn
        sx[:] = sxn
        out[O_VCMD, j] = v
        out[O_IREF, j] = i_ref
        out[O_LX, j] = lx
        out[O_LY, j] = ly
        out[O_LZ, j] = lz
        out[O_ET, j] = ox[1]
        out[O_EW, j] = ox[0]
        # ---- scenario: references for t_{k+1}
        t1 = (t_ns + dt_ns) * 1e-9
        ref1 = pk.profile_value(s1k, s1p, s1t, s1v, t1)
        tl1 = pk.load_command(s2k, s2p, s2t, s2v, s3k, s3p, s3t, s3v, fl[F_PASSIVE] != 0, t1, w_m)
        out[O_REF, j] = ref1
        out[O_TL, j] = tl1
        # ---- plant t_k -> t_{k+1} (limits of t_{k-1})
        if k < n:
            enable = (fl[F_PLANT_PROT] == 0 or carry[C_HAS_LIM] == 0.0 or carry[C_LY] >= 0.5)
            (px[0], px[1], px[2], px[3], px[4], px[5], nev, px[7], px[8], px[9]) = plk.dc_plant_period(
                px[0], px[1], px[2], px[3], v, T_load, enable, noise[j], pm, pp, pa, hist, ring, pe)
            px[6] = 0.0 if enable else 1.0
            px[10] += nev
            out[O_PI, j] = px[7]
            out[O_PV, j] = px[5]
            out[O_PTH, j] = px[8]
            out[O_PW, j] = px[9]
        # ---- lagged inputs of period k + 1
        carry[C_VCMD] = v
        carry[C_HAS_VCMD] = 1.0
        if fl[F_SUP] != 0:
            carry[C_LX] = lx
            carry[C_LY] = ly
            carry[C_LZ] = lz
            carry[C_HAS_LIM] = 1.0
        carry[C_REF] = ref1
        carry[C_TL] = tl1
    return k1, DONE


# --------------------------------------------------------------------------- planning
class FusedPlan:
    """The stages of a run by role, with their compiled parameters, or why there is none."""

    def __init__(self, stages):
        self.reason: str | None = None
        self.by_role: dict = {}
        for s in stages:
            role = getattr(s, "FUSED_ROLE", None)
            if role is None or not hasattr(s, "fused_params"):
                self.reason = f"stage {s.name} ({type(s).__name__}) has no compiled kernel"
                return
            if role in self.by_role:
                self.reason = f"two {role} stages ({self.by_role[role].name}, {s.name})"
                return
            owner = next(c for c in type(s).__mro__ if "FUSED_ROLE" in vars(c))
            changed = [m for m in _MIRRORED if getattr(type(s), m, None) is not getattr(owner, m, None)]
            if changed:
                self.reason = (f"stage {s.name} ({type(s).__name__}) overrides {', '.join(changed)} "
                               f"of {owner.__name__}, which its kernel mirrors")
                return
            why = s.fused_unsupported() if hasattr(s, "fused_unsupported") else None
            if why:
                self.reason = f"stage {s.name}: {why}"
                return
            self.by_role[role] = s
        #: which compiled loop: "dc" (:func:`fused_steps`) or "im" (:mod:`drive_rig.fused_im`)
        self.rig = "im" if "im_plant" in self.by_role else "dc"
        needs, allowed = _RIGS[self.rig]
        for need in needs:
            if need not in self.by_role:
                self.reason = f"the fused {self.rig.upper()} loop needs a {need} stage"
                return
        extra = sorted(set(self.by_role) - set(needs) - set(allowed))
        if extra:
            self.reason = f"the fused {self.rig.upper()} loop has no place for {', '.join(extra)}"
            return
        sup = self.by_role.get("supervisor")
        if sup is not None and getattr(sup, "three_phase", False) != (self.rig == "im"):
            self.reason = (f"the supervisor measures a {'three-phase' if sup.three_phase else 'DC'} "
                           f"current, the plant is the {self.rig.upper()} rig's")
            return
        keys = {i.key for s in stages for i in s.inputs_used()}
        if "supervisor" not in self.by_role and "protection_limits" in keys:
            self.reason = "a stage waits for protection_limits but there is no supervisor"

    @property
    def ok(self) -> bool:
        return self.reason is None


#: per rig: the roles the compiled loop needs, and those it may have besides
_RIGS = {"dc": (("dc_plant", "dc_controller", "scenario"), ("supervisor", "load_torque_observer")),
         "im": (("im_plant", "im_controller", "scenario"), ("supervisor",))}


def warm_up(im: bool = True) -> float:
    """Compile (or load from the cache) every kernel of the fused DC loop and, with ``im``,
    of the fused IM loop (:mod:`drive_rig.fused_im`, through ``im_speed_step``) and the
    stages' kernels on the per-stage path; returns seconds."""
    import time

    from . import scenarios
    from .composed import ComposedRun

    t0 = time.perf_counter()
    if im:
        from .fused_im import fused_im_steps

        check_cache(fused_steps, fused_im_steps)
    else:
        check_cache(fused_steps)
    for name in ("speed_step", "im_speed_step") if im else ("speed_step",):
        sc = scenarios.make(name, duration=0.002)
        ComposedRun(sc.stages()).run(sc.duration)
    if im:
        # the per-stage path too, as the node processes call it: a kernel specialisation
        # compiled in a node mid-run stalls the lockstep graph for seconds (the supervisor's
        # watchdog then sees a silent plant), so every rig's stages are exercised here once
        for name in ("speed_step", "load_step", "overload", "seed_closed_loop_step",
                     "im_speed_step", "pmsm_speed_step"):
            sc = scenarios.make(name, duration=0.01)
            ComposedRun(sc.stages(), fused=False).run(sc.duration)
    return time.perf_counter() - t0


#: installed libraries and the standard library: their modules are not followed
_LIBRARY_DIRS = tuple(sorted({os.path.realpath(p) for p in (
    sys.prefix, sys.base_prefix, sys.exec_prefix, sysconfig.get_paths()["stdlib"],
    sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"])}))
_checked: set = set()


def _names(code) -> set:
    """Global and attribute names a function's code (and its nested code) uses."""
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _names(c)
    return names


def _source_module(m) -> bool:
    """``m`` is a module of the project's source (not of an installed library)."""
    f = getattr(m, "__file__", None)
    if not f:
        return False
    f = os.path.realpath(f)
    return not any(f == d or f.startswith(d + os.sep) for d in _LIBRARY_DIRS)


def _direct(d):
    """``(callees, modules)`` of the compiled kernel ``d``: the kernels it calls, by name or
    as ``module.name``, and its own and every source module whose globals it reads (their
    constants are frozen into its code)."""
    g = d.py_func.__globals__
    names = _names(d.py_func.__code__)
    calls, mods = set(), {sys.modules[d.py_func.__module__]}
    for n in names:
        v = g.get(n)
        if isinstance(v, Dispatcher):
            calls.add(v)
        elif isinstance(v, types.ModuleType) and _source_module(v):
            mods.add(v)
            for a in names:
                w = getattr(v, a, None)
                if isinstance(w, Dispatcher):
                    calls.add(w)
    return calls, mods


def kernel_graph(*roots) -> tuple[list, dict]:
    """Every compiled kernel reachable from the kernels ``roots``, callees first, and per
    kernel the source modules compiled into it (its own and, transitively, those of every
    kernel it calls: numba links the callees' code into the caller's cache entry)."""
    order, deps, busy = [], {}, set()

    def visit(d):
        if d in deps or d in busy:
            return
        busy.add(d)
        calls, mods = _direct(d)
        for c in calls:
            visit(c)
            mods |= deps.get(c, set())
        busy.discard(d)
        deps[d] = mods
        order.append(d)

    for r in roots:
        visit(r)
    return order, deps


def kernel_modules(func) -> set:
    """The source modules compiled into the kernel ``func`` (:func:`kernel_graph`)."""
    return kernel_graph(func)[1][func]


def check_cache(*roots) -> list:
    """Refresh the numba caches of every kernel reachable from ``roots`` that a change in
    another module made stale; returns the kernels refreshed.

    numba invalidates a cached kernel only when its *own* file changes, but a caller's cache
    entry holds its callees' code too (e.g. :func:`drive_plant.im_kernels.im_plant_period`
    calling :mod:`drive_plant.plant_kernels`, the fused loops calling every stage's
    kernels). So each cached kernel whose code spans several modules (:func:`kernel_graph`)
    keeps a digest of those modules' sources beside its cache (``<name>.deps.sha256``); when
    it differs the cache is flushed, and a kernel already loaded in this process is
    recompiled (callees before callers, so a caller links the fresh callee). Once per root
    and process; a read-only cache only costs a compile."""
    todo = [r for r in roots if r not in _checked]
    if not todo:
        return []
    _checked.update(todo)
    order, deps = kernel_graph(*todo)
    files: dict = {}
    refreshed = []
    for d in order:
        own = sys.modules[d.py_func.__module__]
        if deps[d] == {own} or not hasattr(d._cache, "cache_path"):
            continue            # numba's own check suffices, or not cached
        try:
            h = hashlib.sha256()
            for m in sorted(deps[d], key=lambda m: m.__name__):
                if m.__name__ not in files:
                    files[m.__name__] = Path(m.__file__).read_bytes()
                h.update(m.__name__.encode() + b"\0" + files[m.__name__])
            digest = h.hexdigest()
            stamp = Path(d._cache.cache_path) / f"{d.py_func.__qualname__}.deps.sha256"
            if stamp.exists() and stamp.read_text() == digest:
                continue
            if d.overloads:
                d.recompile()       # loaded (maybe stale) in this process: compile afresh
            else:
                d._cache.flush()
            refreshed.append(d)
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest)
        except OSError:
            pass   # a read-only cache only costs a compile
    return refreshed


# ---------------------------------------------------------------------------- running
def run_fused(run, plan: FusedPlan, n_steps: int, sink, progress) -> int:
    """Run periods 0 .. ``n_steps`` of ``run`` (a ComposedRun whose initial outputs are
    emitted) compiled; returns the period the per-stage loop continues from (``n_steps + 1``
    when done). Emits every output to ``sink`` in the per-stage order and counts them. The
    IM rig's plan runs :func:`drive_rig.fused_im.run_fused_im`."""
    if plan.rig == "im":
        from .fused_im import run_fused_im

        return run_fused_im(run, plan, n_steps, sink, progress)
    check_cache(fused_steps)
    R = plan.by_role
    plant, ctrl, scen = R["dc_plant"], R["dc_controller"], R["scenario"]
    sup, obs = R.get("supervisor"), R.get("load_torque_observer")
    dt_ns = run.dt_ns
    P = plant.fused_params()
    C = ctrl.fused_params()
    S = scen.fused_params()
    px, cx = plant.fused_state(), ctrl.fused_state()
    SP, sx = supervisor_arrays(sup)
    if obs is not None:
        PO, ox = obs.fused_params(), obs.fused_state()
    else:
        PO, ox = np.zeros(8), np.zeros(5)
    fl = np.array([sup is not None, obs is not None, P["use_protection"], P["use_load"],
                   C["use_protection"], S["passive"], C["kind"], C["nan_from_ns"] >= 0],
                  dtype=np.int64)
    ref0 = run.store["speed_reference"][0]["velocity"]
    tl0 = run.store["load_torque_command"][0]["torque_z"]
    carry = np.array([ref0, tl0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    adc = P["adc"]
    order = [s for s in run.reactive]
    out = np.zeros((N_OUT, min(CHUNK, n_steps + 1)))

    def block(k, k1):
        m = min(k1, n_steps) - k             # plant periods in this chunk
        rng_state = (adc.rng.bit_generator.state, adc._block, adc._pos)
        noise = adc.normals(max(m, 0))
        k_done, why = fused_steps(
            k, k1, n_steps, dt_ns, fl, P["pm"], P["pp"], P["pa"], P["pe"], P["hist"], P["ring"], px,
            noise, C["cp"], cx, *C["voltage_profile"], SP, sx, PO, ox,
            *S["speed"], *S["load"], *S["gain"], carry, out)
        if k_done < k1:
            # give back the normals the compiled loop did not use
            adc.rng.bit_generator.state, adc._block, adc._pos = rng_state
            adc.normals(min(k_done, n_steps) - k)
        _emit(run, order, plan, out, k, k_done, n_steps, dt_ns, sink)
        return k_done, why

    k, why = run_blocks(n_steps, block, progress)
    # the stages get their state back (end of run or hand-over)
    plant.fused_restore(px, min(k, n_steps))
    ctrl.fused_restore(cx)
    if sup is not None:
        sup.fused_restore(sx, k)
    if obs is not None:
        obs.fused_restore(ox)
    command = {"x": float(carry[C_VCMD]), "y": 0.0, "z": 0.0} if carry[C_HAS_VCMD] else None
    return finish(run, plant, k, n_steps, why, HAND_REASONS, carry, command,
                  limits_of(carry, C_LX, C_HAS_LIM) if sup is not None else None)


# ------------------------------------------------- scaffolding shared with drive_rig.fused_im
def supervisor_arrays(sup) -> tuple:
    """``(parameters, state)`` of the supervisor for a compiled loop; zeros without one."""
    if sup is None:
        return np.zeros(10), np.zeros(8)
    return sup.fused_params(), sup.fused_state()


def run_blocks(n_steps: int, block, progress) -> tuple[int, int]:
    """Periods 0 .. ``n_steps`` in blocks of at most :data:`CHUNK`: ``block(k0, k1)`` runs
    periods ``k0 .. k1 - 1`` compiled and returns ``(k_done, why)``; stops at the first
    hand-over (``why != DONE``). Returns the period reached and why the loop stopped."""
    chunk = min(CHUNK, n_steps + 1)
    k, why = 0, DONE
    while k <= n_steps:
        k, why = block(k, min(k + chunk, n_steps + 1))
        if why != DONE:
            break
        if progress is not None:
            progress(min(k, n_steps), n_steps)
    return k, why


def limits_of(carry, c_lx: int, c_has: int) -> dict | None:
    """The protection limits of ``t_{k-1}`` in the compiled loop's ``carry`` (rows
    ``c_lx .. c_lx + 2``, present when row ``c_has`` is set), or None."""
    if not carry[c_has]:
        return None
    return {"x": float(carry[c_lx]), "y": float(carry[c_lx + 1]), "z": float(carry[c_lx + 2])}


def finish(run, plant, k: int, n_steps: int, why: int, reasons: dict, carry, command, limits) -> int:
    """End of a compiled run: note the hand-over (if any) on ``run`` and fill the per-stage
    loop's store for period ``k``: the plant's and scenario's outputs at ``t_k`` (``carry``
    rows ``C_REF``, ``C_TL``: the first two in every compiled loop), the voltage
    ``command`` and the ``limits`` of ``t_{k-1}`` (dicts, None: none). Returns the period
    the per-stage loop continues from."""
    dt_ns = run.dt_ns
    if why == DONE:
        run.fused_note = None
        return n_steps + 1
    run.fused_note = (f"handed over to the per-stage loop at t = {k * dt_ns * 1e-9:.6f} s: "
                      f"{reasons[why]}")
    run.store.clear()
    t_k = k * dt_ns
    for key, values in plant._outputs().items():
        run.store[key][t_k] = values
    run.store["speed_reference"][t_k] = {"position": None, "velocity": float(carry[C_REF]),
                                         "effort": None}
    run.store["load_torque_command"][t_k] = {"torque_z": float(carry[C_TL]), "force_z": 0.0}
    if k >= 1:
        t_p = t_k - dt_ns
        if command is not None:
            run.store["voltage_command"][t_p] = command
        if limits is not None:
            run.store["protection_limits"][t_p] = limits
    return k


def count_periods(counts, roles, keys: dict, plant_role: str, m: int, n_plant: int,
                  n_status: int | None) -> None:
    """Advance the run's message ``counts`` by a block of ``m`` periods: every output of the
    reactive ``roles`` (``keys[role]``) ``m`` times, the supervisor's ``n_status`` status
    messages (None: no supervisor), the plant's outputs ``n_plant`` times (the last period
    has none)."""
    for role in roles:
        for key in keys[role]:
            counts[key] += m
    if n_status is not None:
        counts["protection_status"] += n_status
    for key in keys[plant_role]:
        counts[key] += n_plant


def _emit(run, order, plan, out, k0, k1, n_steps, dt_ns, sink) -> None:
    """Count periods ``k0 .. k1 - 1`` of the output block and hand them to the sink in the
    per-stage run's order (reactive stages in the run's order, then the plant)."""
    if k1 <= k0:
        return
    m = k1 - k0
    roles = [s.FUSED_ROLE for s in order]
    n_plant = min(k1, n_steps) - k0
    sup = plan.by_role.get("supervisor")
    count_periods(run.counts, roles, _KEYS, "dc_plant", m, n_plant,
                  int(out[O_EMIT, :m].sum()) if sup is not None else None)
    if sink is None:
        return
    cols = out[:, :m].tolist()
    vc, ir, rf, tl = cols[O_VCMD], cols[O_IREF], cols[O_REF], cols[O_TL]
    lx, ly, lz, em = cols[O_LX], cols[O_LY], cols[O_LZ], cols[O_EMIT]
    et, ew = cols[O_ET], cols[O_EW]
    pi, pv, pth, pw = cols[O_PI], cols[O_PV], cols[O_PTH], cols[O_PW]
    level, kind = cols[O_LEVEL], cols[O_KIND]
    for j in range(m):
        k = k0 + j
        t_k = k * dt_ns
        t_1 = t_k + dt_ns
        for role in roles:
            if role == "dc_controller":
                sink("voltage_command", t_k, {"x": vc[j], "y": 0.0, "z": 0.0})
                sink("current_reference", t_k, {"x": ir[j], "y": 0.0, "z": 0.0})
            elif role == "scenario":
                sink("speed_reference", t_1, {"position": None, "velocity": rf[j], "effort": None})
                sink("load_torque_command", t_1, {"torque_z": tl[j], "force_z": 0.0})
            elif role == "supervisor":
                sink("protection_limits", t_k, {"x": lx[j], "y": ly[j], "z": lz[j]})
                if em[j]:
                    sink("protection_status", t_k, sup.fused_status(
                        int(kind[j]), lx[j], ly[j] >= 0.5, lz[j], int(level[j])))
            else:
                sink("load_torque_estimate", t_k, {"torque_z": et[j], "force_z": ew[j]})
        if k < n_steps:
            sink("clock", t_1, {})
            sink("phase_currents", t_1, {"x": pi[j], "y": 0.0, "z": 0.0})
            sink("phase_voltages", t_1, {"x": pv[j], "y": 0.0, "z": 0.0})
            sink("shaft", t_1, {"position": pth[j], "velocity": pw[j], "effort": None})


_KEYS = {"dc_controller": ("voltage_command", "current_reference"),
         "scenario": ("speed_reference", "load_torque_command"),
         "supervisor": ("protection_limits",),
         "load_torque_observer": ("load_torque_estimate",),
         "dc_plant": ("clock", "phase_currents", "phase_voltages", "shaft")}

