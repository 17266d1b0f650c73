"""Recordings from elsewhere (shared/design/rig-contract.md), read by the rig's bag tools.

Everything here is built WITHOUT the rig's code: the bags are written directly with
``rosbags`` (typestore ROS2_JAZZY, the contract's topic names, message types and units), the
CSV recordings with the ``csv`` module and their sidecars with ``yaml``, and the signals come
from an independent simulation of the DC machine of the contract's sidecar keys (seed 002,
eqs. (1)-(2), exact zero-order-hold discretisation). The builders are reused by
``tests/integration/test_contract_foreign.py`` (``rig inspect``, ``rig diagnose``, ``rig replay``).
"""

from __future__ import annotations

import csv
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.linalg import expm

TS = get_typestore(Stores.ROS2_JAZZY)

# -- the contract, transcribed by hand (not imported from drive_core.topics) -----------------
CONTRACT_TOPICS = {            # relative name -> message type
    "plant/phase_currents": "geometry_msgs/msg/Vector3Stamped",
    "plant/phase_voltages": "geometry_msgs/msg/Vector3Stamped",
    "control/voltage_command": "geometry_msgs/msg/Vector3Stamped",
    "plant/shaft": "sensor_msgs/msg/JointState",
    "load/torque_command": "geometry_msgs/msg/WrenchStamped",
    "plant/temperature/stator": "sensor_msgs/msg/Temperature",
    "plant/temperature/rotor": "sensor_msgs/msg/Temperature",
    "control/speed_reference": "sensor_msgs/msg/JointState",
}
CLOCK = ("/clock", "rosgraph_msgs/msg/Clock")
CSV_COLUMNS = ("t", "ia", "ib", "ic", "id", "iq", "va", "vb", "vc", "va_ref", "vb_ref", "vc_ref",
               "theta_m", "omega_m", "torque_shaft", "torque_load_cmd", "temp_stator", "temp_rotor",
               "omega_ref")
EFFECT_NAMES = {"cogging", "flux_harmonics", "coulomb_friction", "viscous_friction", "inertia_error",
                "thermal_resistance", "deep_bar", "dead_time", "saturation", "back_emf_error",
                "current_sensor_offset", "current_sensor_gain"}
#: the contract's sidecar for a DC machine: exactly its keys (dc: R, L, Ke, Kt, J, B)
SIDECAR = {"machine": "dc", "parameters": {"R": 2.0, "L": 0.005, "Ke": 0.5, "Kt": 0.5, "J": 2.0e-4,
                                           "B": 1.0e-4}}
SIDECAR_FULL = {**SIDECAR, "rated": {"T": 2.0, "I": 5.0, "V": 300.0, "omega": 300.0},
                "converter": {"V_dc": 400.0, "f_pwm": 10000.0}, "sensors": {"encoder_cpr": 4096}}
DT = 1.0e-4


# -- an independent DC drive: plant, cascaded PI, sensors ----------------------------------------

def simulate_dc(duration: float = 1.0, load: float = 0.4, params: dict | None = None, dt: float = DT,
                seed: int = 0, tau_load: float = 1.0e-3, noise: float = 0.01, cpr: int = 4096,
                n_steps: int = 2) -> dict:
    """Speed steps (``n_steps`` levels) and a load step on a DC machine (seed 002 eqs.
    (1)-(2)), sampled every ``dt``.

    ``L di/dt = v - R i - Ke omega``, ``J domega/dt = Kt i - B omega - T_L``, the load machine
    following its command with lag ``tau_load`` [s]; voltage held over each period (exact
    discretisation with ``expm``). Measurements: current + Gaussian noise [A], angle floored to
    the encoder count [rad], speed [rad/s]. ``va_ref`` at ``t_k`` is applied over
    ``[t_k, t_k+1]``; ``va`` at ``t_k`` is the mean over the period ending at ``t_k``.
    Returns SI arrays keyed by the contract's CSV columns.
    """
    p = dict(SIDECAR["parameters"], **(params or {}))
    R, L, Ke, Kt, J, B = (p[k] for k in ("R", "L", "Ke", "Kt", "J", "B"))
    A = np.array([[-R / L, -Ke / L, 0, 0], [Kt / J, -B / J, 0, -1 / J], [0, 1, 0, 0],
                  [0, 0, 0, -1 / tau_load]])
    Bu = np.array([[1 / L, 0], [0, 0], [0, 0], [0, 1 / tau_load]])
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4:] = A, Bu
    E = expm(M * dt)
    Ad, Bd = E[:4, :4], E[:4, 4:]
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    if n_steps == 2:
        w_ref = np.where(t < 0.05 * duration, 0.0, np.where(t < 0.5 * duration, 100.0, -60.0))
    else:   # a staircase of n_steps levels between +-100 rad/s
        levels = 100.0 * np.cos(np.pi * (np.arange(n_steps) + 0.5) * 7 / n_steps)
        w_ref = levels[np.minimum((t / duration * n_steps).astype(int), n_steps - 1)]
    cmd = np.where((t > 0.3 * duration) & (t < 0.8 * duration), load, 0.0)
    rng = np.random.default_rng(seed)
    x = np.zeros(4)                      # i [A], omega [rad/s], theta [rad], T_L [N m]
    s_w = s_i = 0.0
    out = {k: np.zeros(n) for k in ("ia", "omega_m", "theta_m", "va_ref", "va")}
    v_prev = 0.0
    count = 2 * np.pi / cpr
    for k in range(n):
        i_meas = x[0] + noise * rng.standard_normal()
        out["ia"][k] = i_meas
        out["theta_m"][k] = np.floor(x[2] / count) * count
        out["omega_m"][k] = x[1]
        out["va"][k] = v_prev
        e = w_ref[k] - x[1]
        s_w += e * dt
        i_ref = np.clip(0.05 * e + 2.0 * s_w, -5.0, 5.0)
        ei = i_ref - i_meas
        s_i += ei * dt
        v = float(np.clip(20.0 * ei + 2000.0 * s_i + Ke * x[1], -390.0, 390.0))
        out["va_ref"][k] = v
        x = Ad @ x + Bd @ np.array([v, cmd[k]])
        v_prev = v
    out.update(t=t, omega_ref=w_ref, torque_load_cmd=cmd)
    return out


#: the contract's own example sidecar (pmsm)
SIDECAR_PMSM = {"machine": "pmsm",
                "parameters": {"R": 0.34, "Ld": 0.002, "Lq": 0.002, "psi_pm": 0.0957, "p": 4, "J": 0.0016,
                               "B": 1.0e-4, "Ns": 24},
                "rated": {"T": 9.5}, "converter": {"V_dc": 300.0, "f_pwm": 10000.0},
                "sensors": {"encoder_cpr": 4096}}


def simulate_pmsm(duration: float = 1.0, load: float = 2.0, dt: float = DT, seed: int = 0,
                  tau_load: float = 1.0e-3, noise: float = 0.01, cpr: int = 4096, n_steps: int = 6,
                  substeps: int = 4) -> dict:
    """An ideal PMSM (sinusoidal flux, no cogging, no iron loss) under FOC with i_d = 0.

    dq model (amplitude-invariant Park, d axis on the magnet, seed 003 eq. (2) without
    harmonics): ``v_d = R i_d + Ld di_d/dt - omega_e Lq i_q``, ``v_q = R i_q + Lq di_q/dt +
    omega_e (Ld i_d + psi_pm)``, ``J domega/dt = 3/2 p psi_pm i_q - B omega - T_L``. The
    inverter holds the stationary-frame voltage of each command over the period while the
    rotor turns (RK4, ``substeps`` per period). Measurements: phase currents + noise [A],
    floored encoder angle [rad], speed [rad/s]; ``va_ref..vc_ref`` applied over [t_k, t_k+1].
    """
    P = SIDECAR_PMSM["parameters"]
    R, Ld, Lq, psi, pp, J, B = (P[k] for k in ("R", "Ld", "Lq", "psi_pm", "p", "J", "B"))
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    levels = 100.0 * np.cos(np.pi * (np.arange(n_steps) + 0.5) * 5 / n_steps)
    w_ref = levels[np.minimum((t / duration * n_steps).astype(int), n_steps - 1)]
    cmd = np.where((t > 0.3 * duration) & (t < 0.8 * duration), load, 0.0)
    rng = np.random.default_rng(seed)
    count = 2 * np.pi / cpr
    c23 = 2 * np.pi / 3

    def f(x, v_al, v_be, c):
        i_d, i_q, w, th, T_L = x
        the = pp * th
        v_d = np.cos(the) * v_al + np.sin(the) * v_be
        v_q = -np.sin(the) * v_al + np.cos(the) * v_be
        we = pp * w
        return np.array([(v_d - R * i_d + we * Lq * i_q) / Ld,
                         (v_q - R * i_q - we * (Ld * i_d + psi)) / Lq,
                         (1.5 * pp * (psi * i_q + (Ld - Lq) * i_d * i_q) - B * w - T_L) / J,
                         w, (c - T_L) / tau_load])

    x = np.zeros(5)
    s_w = s_d = s_q = 0.0
    out = {k: np.zeros(n) for k in ("ia", "ib", "ic", "omega_m", "theta_m", "va_ref", "vb_ref", "vc_ref")}
    h = dt / substeps
    for k in range(n):
        i_d, i_q, w, th, _ = x
        the = pp * th
        i_abc = [i_d * np.cos(the - j * c23) - i_q * np.sin(the - j * c23) for j in range(3)]
        i_abc = [i + noise * rng.standard_normal() for i in i_abc]
        for j, c in enumerate(("ia", "ib", "ic")):
            out[c][k] = i_abc[j]
        th_m = np.floor(th / count) * count
        out["theta_m"][k], out["omega_m"][k] = th_m, w
        # FOC on the measurements: Clarke/Park at the encoder angle, PI, decoupling
        al = (2 * i_abc[0] - i_abc[1] - i_abc[2]) / 3
        be = (i_abc[1] - i_abc[2]) / np.sqrt(3)
        th_e = pp * th_m
        id_m = np.cos(th_e) * al + np.sin(th_e) * be
        iq_m = -np.sin(th_e) * al + np.cos(th_e) * be
        e = w_ref[k] - w
        s_w += e * dt
        iq_ref = float(np.clip(0.3 * e + 10.0 * s_w, -20.0, 20.0))
        s_d += (0.0 - id_m) * dt
        s_q += (iq_ref - iq_m) * dt
        we = pp * w
        v_d = 6.0 * (0.0 - id_m) + 1000.0 * s_d - we * Lq * iq_m
        v_q = 6.0 * (iq_ref - iq_m) + 1000.0 * s_q + we * (Ld * id_m + psi)
        th_v = th_e + 0.5 * we * dt            # the period's mean rotor angle
        v_al = np.cos(th_v) * v_d - np.sin(th_v) * v_q
        v_be = np.sin(th_v) * v_d + np.cos(th_v) * v_q
        mag = np.hypot(v_al, v_be)
        lim = SIDECAR_PMSM["converter"]["V_dc"] / np.sqrt(3) * 0.95
        if mag > lim:
            v_al, v_be = v_al * lim / mag, v_be * lim / mag
        out["va_ref"][k] = v_al
        out["vb_ref"][k] = -0.5 * v_al + np.sqrt(3) / 2 * v_be
        out["vc_ref"][k] = -0.5 * v_al - np.sqrt(3) / 2 * v_be
        for _ in range(substeps):
            k1 = f(x, v_al, v_be, cmd[k])
            k2 = f(x + 0.5 * h * k1, v_al, v_be, cmd[k])
            k3 = f(x + 0.5 * h * k2, v_al, v_be, cmd[k])
            k4 = f(x + h * k3, v_al, v_be, cmd[k])
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    out.update(t=t, omega_ref=w_ref, torque_load_cmd=cmd)
    return out


# -- bags written with rosbags directly ---------------------------------------------------------

def _stamp(t_ns: int):
    T = TS.types
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(t_ns // 10**9),
                                                                          nanosec=int(t_ns % 10**9)),
                                    frame_id="")


def contract_streams(sig: dict, ns: str = "/rig", every: dict | None = None, clock: bool = True,
                     voltages: bool = True, load: bool = True, reference: bool = True,
                     shaft_names=("motor_shaft",), effort: bool = False) -> list:
    """The contract's topics for ``sig`` as ``(topic, type, [(log_ns, msg), ...])`` streams.

    ``every``: per relative name, keep every n-th sample (mixed rates). DC machine: x =
    armature quantity, y = z = 0; JointState ``name = ["motor_shaft"]``, effort empty unless a
    torque sensor is simulated (``effort``).
    """
    T = TS.types
    V3S, V3 = T["geometry_msgs/msg/Vector3Stamped"], T["geometry_msgs/msg/Vector3"]
    JS, WS, W = T["sensor_msgs/msg/JointState"], T["geometry_msgs/msg/WrenchStamped"], T["geometry_msgs/msg/Wrench"]
    every = every or {}
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)
    n = len(t_ns)
    empty = np.array([], dtype=np.float64)

    def idx(rel):
        return range(0, n, every.get(rel, 1))

    def v3(rel, cols):
        # three-phase: x, y, z = phases a, b, c; DC machine: x only, y = z = 0
        xs = [sig[c] if c in sig else np.zeros(n) for c in cols]
        return (f"{ns}/{rel}", V3S.__msgtype__,
                [(int(t_ns[k]), V3S(header=_stamp(t_ns[k]), vector=V3(x=float(xs[0][k]), y=float(xs[1][k]),
                                                                      z=float(xs[2][k]))))
                 for k in idx(rel)])

    streams = [v3("plant/phase_currents", ("ia", "ib", "ic"))]
    if voltages:
        if "va" in sig:
            streams.append(v3("plant/phase_voltages", ("va", "vb", "vc")))
        streams.append(v3("control/voltage_command", ("va_ref", "vb_ref", "vc_ref")))
    names = list(shaft_names)
    streams.append((f"{ns}/plant/shaft", JS.__msgtype__, [
        (int(t_ns[k]), JS(header=_stamp(t_ns[k]), name=names,
                          position=np.array([sig["theta_m"][k]] * len(names)),
                          velocity=np.array([sig["omega_m"][k]] * len(names)),
                          effort=np.array([0.0] * len(names)) if effort else empty))
        for k in idx("plant/shaft")]))
    if load:
        zero = V3(x=0.0, y=0.0, z=0.0)
        streams.append((f"{ns}/load/torque_command", WS.__msgtype__, [
            (int(t_ns[k]), WS(header=_stamp(t_ns[k]), wrench=W(force=zero, torque=V3(
                x=0.0, y=0.0, z=float(sig["torque_load_cmd"][k]))))) for k in idx("load/torque_command")]))
    if reference:
        streams.append((f"{ns}/control/speed_reference", JS.__msgtype__, [
            (int(t_ns[k]), JS(header=_stamp(t_ns[k]), name=["motor_shaft"], position=empty,
                              velocity=np.array([sig["omega_ref"][k]]), effort=empty))
            for k in idx("control/speed_reference")]))
    if clock:
        C = T["rosgraph_msgs/msg/Clock"]
        streams.append((CLOCK[0], CLOCK[1], [(int(t_ns[k]), C(clock=_stamp(t_ns[k]).stamp)) for k in range(n)]))
    return streams


def description_stream(description: dict, ns: str = "/rig") -> tuple:
    """The experiment description as one YAML std_msgs/String at t = 0 (the rig's topic name)."""
    S = TS.types["std_msgs/msg/String"]
    return (f"{ns}/experiment/description", "std_msgs/msg/String",
            [(0, S(data=yaml.safe_dump(description, sort_keys=False)))])


def write_bag(path: Path, streams: list, custom: dict | None = None, typestore=TS) -> Path:
    """A rosbag2 directory (MCAP, CDR) written by rosbags, log time = header stamp."""
    w = Writer(Path(path), version=8, storage_plugin=StoragePlugin.MCAP)
    for k, v in (custom or {}).items():
        w.set_custom_data(k, v)
    w.open()
    items = []
    for name, typ, msgs in streams:
        conn = w.add_connection(name, typ, typestore=typestore)
        items += [(t, i, conn, typ, m) for i, (t, m) in enumerate(msgs)]
    items.sort(key=lambda x: (x[0], x[1]))
    for t, _i, conn, typ, msg in items:
        w.write(conn, int(t), typestore.serialize_cdr(msg, typ))
    w.close()
    return Path(path)


def custom_type_stream(sig: dict, ns: str = "/rig", every: int = 10):
    """A topic of a vendor message type Jazzy does not know (schema carried by the MCAP)."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg("std_msgs/Header header\nfloat64 dc_link\nstring mode\n",
                                   "acme_msgs/msg/DriveState"))
    A = ts.types["acme_msgs/msg/DriveState"]
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)
    msgs = [(int(t_ns[k]), A(header=_stamp(t_ns[k]), dc_link=400.0, mode="run")) for k in range(0, len(t_ns), every)]
    return ts, (f"{ns}/plant/dc_link", "acme_msgs/msg/DriveState", msgs)


def truncate(bag: Path, out: Path, fraction: float = 0.6) -> Path:
    """A copy of ``bag`` whose .mcap is cut at ``fraction`` of its size (interrupted copy)."""
    shutil.copytree(bag, out)
    f = next(out.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: int(len(data) * fraction)])
    return out


# -- CSV recordings written with the csv module ---------------------------------------------------

def write_csv(path: Path, sig: dict, columns, sidecar: dict | None = SIDECAR) -> Path:
    """A contract CSV (one header row, comma separated) and its ``<name>.yaml`` sidecar."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(columns))
        for k in range(len(sig["t"])):
            w.writerow([repr(float(sig[c][k])) for c in columns])
    if sidecar is not None:
        Path(path).with_suffix(".yaml").write_text(yaml.safe_dump(sidecar, sort_keys=False))
    return Path(path)


FULL_COLUMNS = ("t", "ia", "va", "va_ref", "theta_m", "omega_m", "torque_load_cmd", "omega_ref")


# =================================================================================================
# unit tests: read_bag / read_csv / inspect on these recordings (no ROS)
# =================================================================================================

from drive_core.errors import BagError, ParameterError, RigError  # noqa: E402
from drive_rig.bagio import (BagWarning, inspect_bag, inspect_csv, read_bag, read_csv,  # noqa: E402
                             resolve_topics)


@pytest.fixture(scope="module")
def sig():
    return simulate_dc(duration=0.1)


@pytest.fixture(scope="module")
def clean_bag(sig, tmp_path_factory):
    path = tmp_path_factory.mktemp("foreign") / "clean"
    return write_bag(path, contract_streams(sig) + [description_stream({"machine": SIDECAR_FULL})])


def test_every_contract_topic_reads_back_with_its_values(sig, clean_bag):
    rec = read_bag(clean_bag)
    assert rec.namespace == "/rig"
    for rel, typ in CONTRACT_TOPICS.items():
        if "temperature" in rel:
            continue
        assert rec.types[f"/rig/{rel}"] == typ
    assert rec.types["/clock"] == CLOCK[1]
    n = len(sig["t"])
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)
    for col in ("ia", "va", "va_ref", "theta_m", "omega_m", "torque_load_cmd", "omega_ref"):
        t, x = rec.column(col)
        assert len(x) == n and np.array_equal(x, sig[col]), col
        assert np.allclose(t, sig["t"], atol=1e-12, rtol=0)
    shaft = rec.topic("shaft")
    assert np.array_equal(shaft.t_ns, t_ns) and np.array_equal(shaft.log_t_ns, shaft.t_ns)
    assert np.isnan(shaft.effort).all()                 # no torque sensor: effort empty
    assert rec.machine.machine == "dc" and rec.machine.parameters.Kt == 0.5
    assert rec.machine.converter.V_dc == 400.0 and rec.machine.sensors.encoder_cpr == 4096
    assert rec.machine.rated.T == 2.0


def test_description_given_as_the_sidecar_itself_names_the_machine(sig, tmp_path):
    bag = write_bag(tmp_path / "b", contract_streams(sig) + [description_stream({**SIDECAR, "seed": 3})])
    rec = read_bag(bag)
    assert rec.machine.machine == "dc" and rec.machine.parameters.R == 2.0
    assert "R=2" in inspect_bag(bag)


def test_no_description_says_where_the_rig_looks(sig, tmp_path):
    bag = write_bag(tmp_path / "b", contract_streams(sig))
    assert read_bag(bag).machine is None
    text = inspect_bag(bag)
    assert "no description" in text and "/rig/experiment/description" in text and "--model" in text


def test_other_namespace_and_optional_parts_absent(sig, tmp_path):
    streams = contract_streams(sig, ns="/bench1", clock=False, voltages=False, load=False, reference=False)
    bag = write_bag(tmp_path / "b", streams + [description_stream({"machine": SIDECAR}, ns="/bench1")])
    rec = read_bag(bag)
    assert rec.namespace == "/bench1"
    assert rec.has("phase_currents") and rec.has("shaft") and not rec.has("clock")
    assert not rec.has("phase_voltages") and not rec.has("load_torque_command")
    assert np.array_equal(rec.column("omega_m")[1], sig["omega_m"])
    assert resolve_topics(bag, ["phase_currents", "shaft", "clock"]) == {
        "phase_currents": "/bench1/plant/phase_currents", "shaft": "/bench1/plant/shaft", "clock": None}
    with pytest.raises(BagError, match="lacks topic /bench1/plant/phase_voltages"):
        rec.topic("phase_voltages")


def test_unknown_topics_and_vendor_types_are_listed_not_fatal(sig, tmp_path):
    ts, vendor = custom_type_stream(sig)
    F64 = TS.types["std_msgs/msg/Float64"]
    extra = ("/diag/dc_bus", "std_msgs/msg/Float64", [(0, F64(data=400.0)), (5_000_000, F64(data=401.0))])
    bag = write_bag(tmp_path / "b", contract_streams(sig) + [vendor, extra], typestore=ts)
    rec = read_bag(bag)
    assert rec.topics["/rig/plant/dc_link"] == len(vendor[2]) and rec.topics["/diag/dc_bus"] == 2
    with pytest.raises(BagError, match="does not decode"):
        rec.topic("/rig/plant/dc_link")
    assert np.array_equal(rec.column("ia")[1], sig["ia"])
    text = inspect_bag(bag)
    assert "acme_msgs/msg/DriveState" in text and "/diag/dc_bus" in text


def test_mixed_rates_keep_their_own_stamps(sig, tmp_path):
    bag = write_bag(tmp_path / "b", contract_streams(sig, every={"plant/shaft": 5, "control/speed_reference": 10}))
    rec = read_bag(bag)
    assert len(rec.topic("shaft")) == len(range(0, len(sig["t"]), 5))
    assert np.diff(rec.topic("shaft").t_ns).max() == 5 * 100_000
    assert len(rec.topic("phase_currents")) == len(sig["t"])


def test_wrong_type_on_a_contract_name_is_named(sig, tmp_path):
    V3S, V3 = TS.types["geometry_msgs/msg/Vector3Stamped"], TS.types["geometry_msgs/msg/Vector3"]
    streams = [s for s in contract_streams(sig) if s[0] != "/rig/plant/shaft"]
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)
    streams.append(("/rig/plant/shaft", V3S.__msgtype__,
                    [(int(t), V3S(header=_stamp(t), vector=V3(x=1.0, y=0.0, z=0.0))) for t in t_ns]))
    bag = write_bag(tmp_path / "b", streams)
    with pytest.warns(BagWarning, match="/rig/plant/shaft has type geometry_msgs/msg/Vector3Stamped"):
        rec = read_bag(bag)
    assert not rec.has("shaft")
    with pytest.raises(BagError, match="contract's type is sensor_msgs/msg/JointState"):
        rec.column("theta_m")
    assert "not the sensor_msgs/msg/JointState of the rig contract" in inspect_bag(bag)


def test_shaft_joint_is_taken_by_name(sig, tmp_path):
    """A JointState with several joints: the contract's ``motor_shaft`` element, not the first."""
    streams = [s for s in contract_streams(sig) if s[0] != "/rig/plant/shaft"]
    JS = TS.types["sensor_msgs/msg/JointState"]
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)
    streams.append(("/rig/plant/shaft", JS.__msgtype__, [
        (int(t), JS(header=_stamp(t), name=["load_shaft", "motor_shaft"],
                    position=np.array([-1.0, sig["theta_m"][k]]), velocity=np.array([-2.0, sig["omega_m"][k]]),
                    effort=np.array([], dtype=np.float64))) for k, t in enumerate(t_ns)]))
    bag = write_bag(tmp_path / "two", streams)
    with pytest.warns(BagWarning, match="'motor_shaft' element is used"):
        rec = read_bag(bag)
    assert np.array_equal(rec.column("theta_m")[1], sig["theta_m"])
    assert np.array_equal(rec.column("omega_m")[1], sig["omega_m"])
    assert np.isnan(rec.column("torque_shaft")[1]).all()
    # several joints, none of them the motor shaft: not silently another joint's values
    streams[-1] = ("/rig/plant/shaft", JS.__msgtype__, [
        (int(t), JS(header=_stamp(t), name=["a", "b"], position=np.array([1.0, 2.0]),
                    velocity=np.array([3.0, 4.0]), effort=np.array([], dtype=np.float64))) for t in t_ns])
    bag = write_bag(tmp_path / "none", streams)
    with pytest.warns(BagWarning, match="not 'motor_shaft'"):
        rec = read_bag(bag)
    assert np.isnan(rec.column("omega_m")[1]).all()
    # one joint of another name: used, with a note
    bag = write_bag(tmp_path / "other", contract_streams(sig, shaft_names=("joint0",)))
    with pytest.warns(BagWarning, match="joint named 'joint0'"):
        rec = read_bag(bag)
    assert np.array_equal(rec.column("omega_m")[1], sig["omega_m"])


def test_torque_sensor_effort_is_the_shaft_torque(sig, tmp_path):
    rec = read_bag(write_bag(tmp_path / "b", contract_streams(sig, effort=True)))
    assert np.array_equal(rec.column("torque_shaft")[1], np.zeros(len(sig["t"])))


def test_nan_samples_pass_through_as_nan(sig, tmp_path):
    s = dict(sig)
    s["ia"] = sig["ia"].copy()
    s["ia"][[10, 20]] = np.nan
    rec = read_bag(write_bag(tmp_path / "b", contract_streams(s)))
    x = rec.column("ia")[1]
    assert np.isnan(x[[10, 20]]).all() and np.isfinite(np.delete(x, [10, 20])).all()


def test_truncated_bag_is_salvaged_and_says_so(sig, clean_bag, tmp_path):
    cut = truncate(clean_bag, tmp_path / "cut", 0.6)
    with pytest.warns(BagWarning, match="truncated"):
        rec = read_bag(cut)
    n = len(rec.topic("phase_currents"))
    assert 0 < n < len(sig["t"])
    assert np.array_equal(rec.column("ia")[1], sig["ia"][:n])
    assert "warning:" in inspect_bag(cut)
    with pytest.raises(BagError, match="truncated or corrupt"):
        read_bag(cut, recover=False)


# -- CSV ----------------------------------------------------------------------------------------

def test_csv_with_exactly_the_contract_columns_and_sidecar(sig, tmp_path):
    path = write_csv(tmp_path / "run.csv", sig, FULL_COLUMNS, SIDECAR_FULL)
    rec = read_csv(path)
    assert not rec.warnings
    for col in FULL_COLUMNS[1:]:
        assert np.array_equal(rec.column(col)[1], sig[col]), col
    assert rec.machine.parameters.Ke == 0.5 and rec.machine.converter.f_pwm == 10000.0
    text = inspect_csv(path)
    assert "[rad/s]" in text and "omega_m" in text and "not a contract column" not in text
    assert inspect_bag(path) == text                     # rig inspect takes a CSV too


def test_csv_column_order_and_missing_optional_columns(sig, tmp_path):
    order = ("t", "omega_m", "theta_m", "ia", "torque_load_cmd", "va_ref")
    rec = read_csv(write_csv(tmp_path / "a.csv", sig, order))
    for col in order[1:]:
        assert np.array_equal(rec.column(col)[1], sig[col]), col
    rec = read_csv(write_csv(tmp_path / "b.csv", sig, ("t", "ia", "omega_m")))
    with pytest.raises(BagError, match="no column 'va_ref'"):
        rec.column("va_ref")
    assert "absent:" in inspect_csv(tmp_path / "b.csv")


def test_csv_all_contract_columns(sig, tmp_path):
    s = {c: sig["t"] * 0.0 + i for i, c in enumerate(CSV_COLUMNS)}
    s["t"] = sig["t"]
    rec = read_csv(write_csv(tmp_path / "all.csv", s, CSV_COLUMNS))
    assert not rec.warnings
    assert set(rec.columns) == set(CSV_COLUMNS)
    for i, c in enumerate(CSV_COLUMNS[1:], start=1):
        assert (rec.column(c)[1] == i).all(), c


def test_csv_refusals_name_the_problem(sig, tmp_path):
    write_csv(tmp_path / "not.csv", sig, ("ia", "omega_m"))
    with pytest.raises(BagError, match="no 't' column"):
        read_csv(tmp_path / "not.csv")
    write_csv(tmp_path / "noside.csv", sig, FULL_COLUMNS, sidecar=None)
    with pytest.raises(BagError, match="missing sidecar"):
        read_csv(tmp_path / "noside.csv")
    bad = {"machine": "dc", "parameters": {**SIDECAR["parameters"], "Rs": 1.0}}
    write_csv(tmp_path / "key.csv", sig, FULL_COLUMNS, bad)
    with pytest.raises(ParameterError, match="unknown parameter.*Rs"):
        read_csv(tmp_path / "key.csv")
    bad = {"machine": "dc", "parameters": {**SIDECAR["parameters"], "R": "2 ohm"}}
    write_csv(tmp_path / "unit.csv", sig, FULL_COLUMNS, bad)
    with pytest.raises(ParameterError, match=r"parameters.R: must be a number \[ohm\]"):
        read_csv(tmp_path / "unit.csv")
    missing = {"machine": "dc", "parameters": {k: v for k, v in SIDECAR["parameters"].items() if k != "Kt"}}
    write_csv(tmp_path / "kt.csv", sig, FULL_COLUMNS, missing)
    with pytest.raises(ParameterError, match="parameters.Kt: missing"):
        read_csv(tmp_path / "kt.csv")
    s = dict(sig)
    s["t"] = sig["t"].copy()
    s["t"][5] = s["t"][4]
    write_csv(tmp_path / "t.csv", s, FULL_COLUMNS)
    with pytest.raises(BagError, match="strictly increasing"):
        read_csv(tmp_path / "t.csv")
    with pytest.raises(RigError):
        inspect_csv(tmp_path / "unit.csv")


def test_csv_unknown_column_and_t_not_first_are_noted(sig, tmp_path):
    s = dict(sig, dc_link=np.full(len(sig["t"]), 400.0))
    rec = read_csv(write_csv(tmp_path / "u.csv", s, ("t", "ia", "omega_m", "dc_link")))
    assert any("dc_link" in w for w in rec.warnings)
    assert "not a contract column" in inspect_csv(tmp_path / "u.csv")
    rec = read_csv(write_csv(tmp_path / "tn.csv", sig, ("ia", "t", "omega_m")))
    assert any("'t' is not the first column" in w for w in rec.warnings)
    assert np.array_equal(rec.column("ia")[1], sig["ia"])


def test_pmsm_sidecar_of_the_contract_example(sig, tmp_path):
    """The contract's own example sidecar (pmsm with Ns, rated, converter, sensors) validates."""
    side = {"machine": "pmsm", "parameters": {"R": 0.34, "Ld": 0.002, "Lq": 0.002, "psi_pm": 0.0957, "p": 4,
                                              "J": 0.0016, "B": 1.0e-4, "Ns": 24},
            "rated": {"T": 9.5}, "converter": {"V_dc": 300.0, "f_pwm": 10000.0}, "sensors": {"encoder_cpr": 4096}}
    s = dict(sig, ib=-0.5 * sig["ia"], ic=-0.5 * sig["ia"])
    rec = read_csv(write_csv(tmp_path / "p.csv", s, ("t", "ia", "ib", "ic", "theta_m", "omega_m"), side))
    m = rec.machine
    assert (m.machine, m.parameters.p, m.parameters.Ns, m.rated.T, m.converter.V_dc) == ("pmsm", 4, 24, 9.5, 300.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.array_equal(rec.column("ic")[1], s["ic"])


def test_header_stamp_is_the_time_even_when_log_time_is_the_arrival(sig, tmp_path):
    """A recorder that logs arrival time (stamp + transport jitter): the data keep their stamps."""
    rng = np.random.default_rng(1)
    streams = [(name, typ, [(t + int(rng.integers(0, 300_000)), m) for t, m in msgs])
               for name, typ, msgs in contract_streams(sig)]
    with pytest.warns(BagWarning, match="log time differs from the header stamp"):
        rec = read_bag(write_bag(tmp_path / "b", streams))
    cur = rec.topic("phase_currents")
    assert np.array_equal(cur.t_ns, np.round(sig["t"] * 1e9).astype(np.int64))
    assert (cur.log_t_ns >= cur.t_ns).all() and (cur.log_t_ns != cur.t_ns).any()
    assert np.array_equal(cur.x, sig["ia"])
    assert np.array_equal(rec.column("omega_m")[1], sig["omega_m"])


def test_real_rig_clock_stamps(sig, tmp_path):
    """Stamps from a real rig's clock (contract: "or the real rig's clock"), description at t = 0."""
    s = dict(sig, t=sig["t"] + 1_765_700_000.0)
    bag = write_bag(tmp_path / "b", contract_streams(s) + [description_stream({"machine": SIDECAR})])
    rec = read_bag(bag)
    assert rec.duration == pytest.approx(0.1, abs=1e-9)
    assert rec.topic("phase_currents").t_ns[0] == 1_765_700_000 * 10**9
    assert "duration:  0.1 s" in inspect_bag(bag)


# =================================================================================================
# unit tests: the diagnosis's input stage on these recordings (drive_diagnosis.signals, no ROS)
# =================================================================================================

@pytest.fixture(scope="module")
def sig_long():
    """0.25 s at 5 kHz: long enough for the diagnosis (>= 0.2 s and 400 samples)."""
    return simulate_dc(duration=0.25, dt=2.0e-4)


def _temperature_stream(sig: dict, every: int, value: float = 40.0, ns: str = "/rig") -> tuple:
    Temp = TS.types["sensor_msgs/msg/Temperature"]
    t_ns = np.round(sig["t"] * 1e9).astype(np.int64)[::every]
    return (f"{ns}/plant/temperature/stator", Temp.__msgtype__,
            [(int(t), Temp(header=_stamp(int(t)), temperature=value + 1e-3 * k, variance=0.0))
             for k, t in enumerate(t_ns)])


def test_diagnosis_takes_a_slow_temperature_and_refuses_a_slow_shaft(sig_long, tmp_path):
    """A 10 Hz winding temperature beside 5 kHz currents is a slow signal: interpolated onto
    the current grid, held at the ends, with a note; a shaft signal at 1/50 of the current
    rate is still refused (a fast signal cannot be recovered by interpolation)."""
    from drive_diagnosis.signals import _on_grid, nominal_model, prepare

    bag = write_bag(tmp_path / "b", contract_streams(sig_long)
                    + [_temperature_stream(sig_long, 500), description_stream({"machine": SIDECAR})])
    rec = read_bag(bag)
    s = prepare(rec, nominal_model(rec))
    t = sig_long["t"]
    ts = t[::500]
    assert len(ts) == 3 and s.n == len(t)
    assert np.allclose(s.temp_stator, np.interp(t, ts, 40.0 + 1e-3 * np.arange(3)), atol=1e-12)
    assert any(n.startswith("temp_stator: a slow signal (3 sample(s), period 0.1 s)") for n in s.notes), s.notes
    with pytest.raises(RigError, match="theta_m is sampled 50 x slower than the currents"):
        _on_grid("theta_m", (t[::50], sig_long["theta_m"][::50]), t, [])
    assert _on_grid("temp_rotor", (t[:1], np.array([30.0])), t, [], slow=True).tolist() == [30.0] * len(t)


def test_diagnosis_refuses_a_recording_without_the_load_command(sig_long, tmp_path):
    """No torque_load_cmd column: refused, naming the column and why (never a zero load
    assumed); a missing current is still named first; a column of zeros is an unloaded shaft."""
    from drive_diagnosis.signals import nominal_model, prepare

    rec = read_csv(write_csv(tmp_path / "n.csv", sig_long, ("t", "ia", "va_ref", "theta_m", "omega_m")))
    with pytest.raises(RigError, match=r"missing signal: load-torque command torque_load_cmd .*"
                                       r"the mechanical equation .* needs the load torque"):
        prepare(rec, nominal_model(rec))
    rec = read_csv(write_csv(tmp_path / "i.csv", sig_long, ("t", "va_ref", "theta_m", "omega_m")))
    with pytest.raises(RigError, match="missing signal: phase current ia"):
        prepare(rec, nominal_model(rec))
    s0 = dict(sig_long, torque_load_cmd=np.zeros_like(sig_long["t"]))
    rec = read_csv(write_csv(tmp_path / "z.csv", s0, ("t", "ia", "va_ref", "theta_m", "omega_m", "torque_load_cmd")))
    s = prepare(rec, nominal_model(rec))
    assert s.T_L is not None and not s.T_L.any()


def test_pmsm_nominal_model_is_what_the_sidecar_or_model_file_says(sig, tmp_path):
    """A PMSM from a contract sidecar (CSV, or a bag whose description names only the machine)
    carries no flux harmonics, cogging or iron loss; a model file's extras give iron loss only
    when their thermal section says so; the rig's own recording (a description with the plant
    node) keeps the Grcar PMAC's (the plant it ran)."""
    from drive_core.pmsm_params import grcar_pmac_extras
    from drive_diagnosis.signals import nominal_model

    s = dict(sig, ib=-0.5 * sig["ia"], ic=-0.5 * sig["ia"])
    cols = ("t", "ia", "ib", "ic", "theta_m", "omega_m")
    rec = read_csv(write_csv(tmp_path / "p.csv", s, cols, SIDECAR_PMSM))
    nom = nominal_model(rec)
    ex = nom.extras
    assert (ex.thermal.k_h, ex.thermal.k_e) == (0.0, 0.0)
    assert ex.cogging.a1 == ex.cogging.b2 == 0.0 and ex.flux.psi_q6 == 0.0
    assert "no flux harmonics, cogging or iron loss" in nom.source
    bag = write_bag(tmp_path / "b", contract_streams(s) + [description_stream({"machine": SIDECAR_PMSM})])
    assert nominal_model(read_bag(bag)).extras.thermal.k_h == 0.0
    model = tmp_path / "m.yaml"
    model.write_text(yaml.safe_dump(SIDECAR_PMSM))
    (tmp_path / "m.extras.yaml").write_text(yaml.safe_dump({"cogging": {"a1": 0.1}}))
    ex = nominal_model(rec, model).extras
    assert (ex.thermal.k_h, ex.thermal.k_e, ex.cogging.a1) == (0.0, 0.0, 0.1)
    (tmp_path / "m.extras.yaml").write_text(yaml.safe_dump({"thermal": {"k_h": 0.02}}))
    ex = nominal_model(rec, model).extras
    assert (ex.thermal.k_h, ex.thermal.k_e) == (0.02, 0.0)
    (tmp_path / "m.extras.yaml").write_text(yaml.safe_dump({"thermal": {"k_h": -1.0}}))
    with pytest.raises(RigError, match=r"model extras\.thermal\.k_h"):
        nominal_model(rec, model)
    own = write_bag(tmp_path / "own", contract_streams(s) + [description_stream(
        {"machine": SIDECAR_PMSM, "nodes": {"plant": {"parameters": {"harmonics": False, "cogging": False}}}})])
    assert nominal_model(read_bag(own)).extras.thermal == grcar_pmac_extras().thermal


def test_a_sidecar_as_a_user_writes_it_nameplate_timing_and_no_electrical_parameters(sig, tmp_path):
    """Contract: nameplate keys a tool does not know are reported, not refused; a
    current-controlled drive's sidecar gives only what the mechanical path uses; the
    ``timing:`` block belongs to the recording, not the machine."""
    side = {"machine": "dc", "parameters": {"Kt": 0.5, "J": 2.0e-4, "B": 1.0e-4},
            "rated": {"T": 2.0, "P": 90.0, "f": 50.0, "IP": "54"},
            "timing": {"control_period": 1.0e-4, "voltage_ref_delay": 1.0}}
    path = write_csv(tmp_path / "cc.csv", sig, ("t", "ia", "theta_m", "torque_load_cmd"), side)
    rec = read_csv(path)
    m = rec.machine
    assert m.unknown == ("R", "L", "Ke") and m.parameters.Kt == 0.5
    assert m.rated.P == 90.0 and m.rated.other == {"IP": "54"}
    assert rec.timing.voltage_ref_delay == 1.0 and rec.timing.control_period == 1.0e-4
    bad = dict(side, timing={"voltage_ref_delay": -2})
    with pytest.raises(ParameterError, match="timing.voltage_ref_delay"):
        read_csv(write_csv(tmp_path / "bad.csv", sig, ("t", "ia"), bad))
    # a bag's description may carry the same block
    bag = write_bag(tmp_path / "b", contract_streams(sig) + [description_stream({**SIDECAR, "timing": {"voltage_ref_delay": 0.5}})])
    assert read_bag(bag).timing.voltage_ref_delay == 0.5
