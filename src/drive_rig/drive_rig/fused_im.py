"""The fused composed run of the induction-motor rig: its whole lockstep loop compiled.

The IM counterpart of :mod:`drive_rig.fused` (which plans the run, holds the shared
scaffolding and dispatches here when the plan's rig is ``"im"``): the IM plant
(:class:`drive_plant.im_plant_stage.IMPlantStage`), the sensorless IRFOC with its global
estimator (:class:`drive_control.irfoc_stage.IRFOCStage`), the supervisor on the
current-vector amplitude and the scenario. :func:`fused_im_steps` runs periods
``k0 .. k1 - 1`` in the per-stage run's order (controller, then supervisor on the
measurements of ``t_k`` with the limits and the voltage command of ``t_{k-1}``; the
estimator after the controller's update, its parameters for the next period; the
scenario one period ahead; then the plant ``t_k -> t_{k+1}``) by calling the kernels the
stages call (:func:`drive_control.irfoc_kernels.irfoc_output`,
:func:`~drive_control.irfoc_kernels.irfoc_update`,
:func:`drive_plant.im_kernels.global_estimator_step`,
:func:`~drive_plant.im_kernels.im_plant_period`, :func:`drive_rig.fused.supervisor_period`,
:mod:`drive_core.profile_kernels`), so the samples are the per-stage run's, bit for bit.
The ADC noise is the plant's own sequence (:meth:`drive_plant.im_plant.IMDrivePlant.normals`).

Recording: with a :class:`drive_rig.composed.DecimatedSink` (a long run's bag) only the
periods it would pass are turned into messages, and its ``produced``/``meant`` counts are
advanced by whole chunks, so the Python cost is per *recorded* period.

Hand-over to the per-stage loop (the period is left untouched): a non-finite controller
input or PI output, the controller disabled by the limits, a latched supervisor trip, a
non-finite plant command.
"""

from __future__ import annotations

import math

import numpy as np

from drive_control import irfoc_kernels as irk
from drive_core import profile_kernels as pk
from drive_plant import im_kernels as imk
from drive_protection import protection_kernels as prk

from . import fused as fz

# output block rows: controller (t_k), supervisor (t_k), scenario (t_{k+1}), plant (t_{k+1})
(O_VA, O_VB, O_VC, O_IDREF, O_IQREF, O_WEST, O_TLEST, O_IQM, O_IQS, O_IDM, O_TSE, O_TRE, O_RRE,
 O_LX, O_LY, O_LZ, O_EMIT, O_LEVEL, O_KIND, O_REF, O_TL,
 O_PIA, O_PIB, O_PIC, O_PVA, O_PVB, O_PVC, O_PTH, O_PW, O_PTS, O_PTR) = range(31)
N_OUT = 31
# flags
F_SUP, F_PLANT_PROT, F_PLANT_LOAD, F_CTRL_PROT, F_PASSIVE = range(5)
# carry: the scenario's outputs for t_k, the voltage command and the limits of t_{k-1}
# (C_REF, C_TL first as in drive_rig.fused, whose finish() reads them)
C_REF, C_TL, C_VA, C_VB, C_VC, C_HAS_V, C_LX, C_LY, C_LZ, C_HAS_LIM = range(10)
HAND_DISABLED = 5
HAND_REASONS = {**fz.HAND_REASONS, fz.HAND_CONTROLLER: "controller input or PI output not finite",
                HAND_DISABLED: "controller disabled by the protection limits"}


@fz._jit
def fused_im_steps(k0, k1, n, dt_ns, dt, fl,
                   x, qp, mp, tq, dbp, R, L, pa, hist, ring, pe, noise,
                   xc, cp, sp, V_dc, xe, ep, etq, edbp, eR, eL,
                   sup_p, sx,
                   s1k, s1p, s1t, s1v, s2k, s2p, s2t, s2v, s3k, s3p, s3t, s3v,
                   carry, out):
    """Periods ``k0 .. k1 - 1`` of the IM rig (module docstring); state arrays in place.

    Returns ``(k, why)``: the first period not done and :data:`drive_rig.fused.DONE` or the
    hand-over reason (that period then untouched)."""
    xcn = xc.copy()
    xen = xe.copy()
    spn = sp.copy()
    sxn = sx.copy()
    o = np.empty(irk.N_CTRL_OUT)
    for k in range(k0, k1):
        j = k - k0
        t_ns = k * dt_ns
        i_a, i_b, i_c = x[26], x[27], x[28]
        w_m = x[30]
        # ---- controller (limits of t_{k-1}), then its estimator
        has_lim = fl[F_CTRL_PROT] != 0 and carry[C_HAS_LIM] != 0.0
        i_s_lim = 0.0
        if has_lim:
            if carry[C_LY] < 0.5:
                return k, HAND_DISABLED
            i_s_lim = irk._pmax(carry[C_LX], 0.0)        # the stage's max(x, 0.0)
        w_ref = carry[C_REF]
        if not (math.isfinite(w_ref) and math.isfinite(i_a) and math.isfinite(i_b)
                and math.isfinite(i_c) and math.isfinite(i_s_lim)):
            return k, fz.HAND_CONTROLLER
        xcn[:] = xc
        if irk.irfoc_output(xcn, cp, sp, w_ref, i_a, i_b, i_c, dt, cp[3], V_dc, i_s_lim, has_lim,
                            0.0, False, 0.0, o) != 0:
            return k, fz.HAND_CONTROLLER
        irk.irfoc_update(xcn, cp, sp, o, dt, o[5], o[6])
        w_mr = sp[0] * xcn[9] + xcn[6] / (sp[1] * irk._pmax(xcn[7], sp[2]))     # (1d)
        xen[:] = xe
        imk.global_estimator_step(xen, ep, etq, edbp, eR, eL, dt, xcn[5], xcn[6], xcn[7], w_mr,
                                  xcn[9])
        spn[:] = sp
        irk.sim_motor_parameters(xen[8], xen[9], xen[10], spn)
        va, vb, vc = o[2], o[3], o[4]
        # ---- supervisor (voltage command of t_{k-1})
        lx = ly = lz = 0.0
        if fl[F_SUP] != 0:
            i_m = prk.current_vector_amplitude(i_a, i_b, i_c)
            latched, lx, ly, lz, emit, level, okind = fz.supervisor_period(
                sx, sxn, sup_p, i_m, abs(i_m), w_m, carry[C_VA], carry[C_HAS_V] != 0.0, t_ns)
            if latched:
                return k, fz.HAND_SUPERVISOR
            out[O_EMIT, j] = 1.0 if emit else 0.0
            out[O_LEVEL, j] = level
            out[O_KIND, j] = okind
        # ---- plant inputs (refusal is handed over)
        T_load = carry[C_TL] if fl[F_PLANT_LOAD] != 0 else 0.0
        if k < n and not (math.isfinite(va) and math.isfinite(vb) and math.isfinite(vc)
                          and math.isfinite(T_load)):
            return k, fz.HAND_PLANT
        # ---- commit period k's reactive stages
        xc[:] = xcn
        xe[:] = xen
        sp[:] = spn
        sx[:] = sxn
        out[O_VA, j] = va
        out[O_VB, j] = vb
        out[O_VC, j] = vc
        out[O_IDREF, j] = o[8]
        out[O_IQREF, j] = o[9]
        out[O_WEST, j] = o[12]
        out[O_TLEST, j] = o[13]
        out[O_IQM, j] = o[18]
        out[O_IQS, j] = o[20]
        out[O_IDM, j] = o[17]
        out[O_TSE, j] = xe[6]
        out[O_TRE, j] = xe[7]
        out[O_RRE, j] = xe[9]
        out[O_LX, j] = lx
        out[O_LY, j] = ly
        out[O_LZ, j] = lz
        # ---- scenario: references for t_{k+1}
        t1 = (t_ns + dt_ns) * 1e-9
        ref1 = pk.profile_value(s1k, s1p, s1t, s1v, t1)
        tl1 = pk.load_command(s2k, s2p, s2t, s2v, s3k, s3p, s3t, s3v, fl[F_PASSIVE] != 0, t1, w_m)
        out[O_REF, j] = ref1
        out[O_TL, j] = tl1
        # ---- plant t_k -> t_{k+1} (limits of t_{k-1})
        if k < n:
            enable = (fl[F_PLANT_PROT] == 0 or carry[C_HAS_LIM] == 0.0 or carry[C_LY] >= 0.5)
            imk.im_plant_period(x, va, vb, vc, T_load, enable, noise[j, 0], noise[j, 1],
                                noise[j, 2], qp, mp, tq, dbp, R, L, pa, hist, ring, pe)
            out[O_PIA, j] = x[26]
            out[O_PIB, j] = x[27]
            out[O_PIC, j] = x[28]
            out[O_PVA, j] = x[22]
            out[O_PVB, j] = x[23]
            out[O_PVC, j] = x[24]
            out[O_PTH, j] = x[29]
            out[O_PW, j] = x[30]
            out[O_PTS, j] = x[9]
            out[O_PTR, j] = x[10]
        # ---- lagged inputs of period k + 1
        carry[C_VA] = va
        carry[C_VB] = vb
        carry[C_VC] = vc
        carry[C_HAS_V] = 1.0
        if fl[F_SUP] != 0:
            carry[C_LX] = lx
            carry[C_LY] = ly
            carry[C_LZ] = lz
            carry[C_HAS_LIM] = 1.0
        carry[C_REF] = ref1
        carry[C_TL] = tl1
    return k1, fz.DONE


_KEYS = {"im_controller": ("voltage_command", "current_reference", "load_torque_estimate",
                           "rfoc_currents", "im_parameter_estimate"),
         "scenario": ("speed_reference", "load_torque_command"),
         "supervisor": ("protection_limits",),
         "im_plant": ("clock", "phase_currents", "phase_voltages", "shaft", "temperature_stator",
                      "temperature_rotor")}


def run_fused_im(run, plan, n_steps: int, sink, progress) -> int:
    """Run periods 0 .. ``n_steps`` of ``run`` compiled (:func:`drive_rig.fused.run_fused`
    for the IM rig); returns the period the per-stage loop continues from."""
    from .composed import DecimatedSink

    fz.check_cache(fused_im_steps)
    R = plan.by_role
    plant, ctrl, scen, sup = R["im_plant"], R["im_controller"], R["scenario"], R.get("supervisor")
    dt_ns = run.dt_ns
    P = plant.fused_params()
    C = ctrl.fused_params()
    S = scen.fused_params()
    x = plant.fused_state()
    xc, xe = ctrl.fused_state()
    sp = C["sp"]
    SP, sx = fz.supervisor_arrays(sup)
    fl = np.array([sup is not None, P["use_protection"], P["use_load"], C["use_protection"],
                   S["passive"]], dtype=np.int64)
    ref0 = run.store["speed_reference"][0]["velocity"]
    tl0 = run.store["load_torque_command"][0]["torque_z"]
    carry = np.zeros(10)
    carry[C_REF], carry[C_TL] = ref0, tl0
    core = plant.plant
    order = [s.FUSED_ROLE for s in run.reactive]
    out = np.zeros((N_OUT, min(fz.CHUNK, n_steps + 1)))
    deci = sink if isinstance(sink, DecimatedSink) else None

    def block(k, k1):
        m = min(k1, n_steps) - k
        noise_state = core.noise_state()
        noise = core.normals(max(m, 0))
        k_done, why = fused_im_steps(
            k, k1, n_steps, dt_ns, ctrl.dt, fl, x, P["qp"], P["mp"], P["tq"], P["dbp"], P["R"], P["L"],
            P["pa"], P["hist"], P["ring"], P["pe"], noise, xc, C["cp"], sp, C["V_dc"], xe,
            *C["estimator"], SP, sx, *S["speed"], *S["load"], *S["gain"], carry, out)
        if k_done < k1:
            core.set_noise_state(noise_state)
            core.normals(min(k_done, n_steps) - k)
        _emit(run, order, sup, out, k, k_done, n_steps, dt_ns, sink, deci)
        return k_done, why

    k, why = fz.run_blocks(n_steps, block, progress)
    plant.fused_restore(x)
    ctrl.fused_restore(xc, xe)
    if sup is not None:
        sup.fused_restore(sx, k)
    command = ({"x": float(carry[C_VA]), "y": float(carry[C_VB]), "z": float(carry[C_VC])}
               if carry[C_HAS_V] else None)
    return fz.finish(run, plant, k, n_steps, why, HAND_REASONS, carry, command,
                     fz.limits_of(carry, C_LX, C_HAS_LIM) if sup is not None else None)


def _emit(run, order, sup, out, k0, k1, n_steps, dt_ns, sink, deci) -> None:
    """Count periods ``k0 .. k1 - 1`` and hand their messages to the sink in the per-stage
    order (reactive stages in the run's order, then the plant); with a
    :class:`~drive_rig.composed.DecimatedSink` only the periods it passes (its counts
    advanced as if every message had gone through it)."""
    if k1 <= k0:
        return
    m = k1 - k0
    n_plant = min(k1, n_steps) - k0
    ks = np.arange(k0, k1)
    emit = out[O_EMIT, :m] != 0.0 if sup is not None else np.zeros(m, dtype=bool)
    n_status = int(emit.sum())
    fz.count_periods(run.counts, order, _KEYS, "im_plant", m, n_plant,
                     n_status if sup is not None else None)
    if sink is None:
        return
    if deci is not None:
        react = ks % deci.every == 0                   # stamped t_k
        ahead = (ks + 1) % deci.every == 0             # stamped t_{k+1}
        plant_rows = ahead & (ks < n_steps)
        n_r, n_a, n_p = int(react.sum()), int(ahead.sum()), int(plant_rows.sum())
        for role in order:
            for key in _KEYS[role]:
                deci.produced[key] += m
                deci.meant[key] += n_a if role == "scenario" else n_r
        if sup is not None:
            deci.produced["protection_status"] += n_status
            deci.meant["protection_status"] += n_status
        for key in _KEYS["im_plant"]:
            deci.produced[key] += n_plant
            deci.meant[key] += n_p
        write = deci.sink
    else:
        react = ahead = plant_rows = np.ones(m, dtype=bool)
        plant_rows = ks < n_steps
        write = sink
    rows = np.nonzero(react | ahead | emit)[0]
    if rows.size == 0:
        return
    cols = out[:, rows].tolist()
    react_l, ahead_l, plant_l, emit_l = (react[rows].tolist(), ahead[rows].tolist(),
                                         plant_rows[rows].tolist(), emit[rows].tolist())
    for i, j in enumerate(rows.tolist()):
        c = [col[i] for col in cols]
        t_k = (k0 + j) * dt_ns
        t_1 = t_k + dt_ns
        for role in order:
            if role == "im_controller":
                if react_l[i]:
                    write("voltage_command", t_k, {"x": c[O_VA], "y": c[O_VB], "z": c[O_VC]})
                    write("current_reference", t_k, {"x": c[O_IDREF], "y": c[O_IQREF], "z": c[O_WEST]})
                    write("load_torque_estimate", t_k, {"torque_z": c[O_TLEST], "force_z": c[O_WEST]})
                    write("rfoc_currents", t_k, {"x": c[O_IQM], "y": c[O_IQS], "z": c[O_IDM]})
                    write("im_parameter_estimate", t_k, {"x": c[O_TSE], "y": c[O_TRE], "z": c[O_RRE]})
            elif role == "supervisor":
                if react_l[i]:
                    write("protection_limits", t_k, {"x": c[O_LX], "y": c[O_LY], "z": c[O_LZ]})
                if emit_l[i]:
                    write("protection_status", t_k, sup.fused_status(
                        int(c[O_KIND]), c[O_LX], c[O_LY] >= 0.5, c[O_LZ], int(c[O_LEVEL])))
            elif ahead_l[i]:
                write("speed_reference", t_1, {"position": None, "velocity": c[O_REF], "effort": None})
                write("load_torque_command", t_1, {"torque_z": c[O_TL], "force_z": 0.0})
        if plant_l[i]:
            write("clock", t_1, {})
            write("phase_currents", t_1, {"x": c[O_PIA], "y": c[O_PIB], "z": c[O_PIC]})
            write("phase_voltages", t_1, {"x": c[O_PVA], "y": c[O_PVB], "z": c[O_PVC]})
            write("shaft", t_1, {"position": c[O_PTH], "velocity": c[O_PW], "effort": None})
            write("temperature_stator", t_1, {"temperature": c[O_PTS], "variance": 0.0})
            write("temperature_rotor", t_1, {"temperature": c[O_PTR], "variance": 0.0})
