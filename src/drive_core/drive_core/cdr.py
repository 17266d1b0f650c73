"""Flat values <-> CDR bytes of the rig's message types (pure: struct, numpy, rosbags).

*Flat values* are the rig's common currency between nodes, the composed runner and the
bag tools: one small ``dict`` per message, keyed by field (the table is in
:mod:`drive_rig.bagio`). The header stamp is an integer number of nanoseconds ``t_ns``.

The ``rosbags`` Jazzy typestore is the reference serialiser (byte-exact, unlike
``rclpy.serialization.serialize_message``: ``shared/design/ros-on-pypi.md``); the
fixed-shape types also have template encoders and layout decoders, checked byte for byte
against rosbags when they are made. The nodes publish these bytes and decode what their
``raw=True`` subscriptions take (the rclpy message objects cost more than a node's whole
period); the bag writer and reader use the same code, so a value crosses a topic and a bag
unchanged.
"""

from __future__ import annotations

import dataclasses
import functools
import struct
from typing import Any, Callable, Mapping

import numpy as np

from drive_core import topics as _topics
from drive_core.errors import BagError, InputError

_NS = 1_000_000_000

VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
TEMPERATURE = "sensor_msgs/msg/Temperature"
CLOCK = "rosgraph_msgs/msg/Clock"
STRING = "std_msgs/msg/String"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"

#: Flat-value fields per message type, as arrays in :class:`TopicData` (numeric ones are
#: float64 arrays, ``data`` and ``status`` object arrays).
FIELDS: dict[str, tuple[str, ...]] = {
    VECTOR3_STAMPED: ("x", "y", "z"),
    JOINT_STATE: ("position", "velocity", "effort"),
    WRENCH_STAMPED: ("torque_z", "force_z"),
    TEMPERATURE: ("temperature", "variance"),
    CLOCK: (),
    STRING: ("data",),
    DIAGNOSTIC_ARRAY: ("status",),
}
_OBJECT_FIELDS = {"data", "status"}


# ---------------------------------------------------------------------------------------
# typestore and flat values <-> messages
# ---------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def typestore():
    """The ``rosbags`` ROS 2 Jazzy typestore (created once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _stamp_ns(stamp) -> int:
    return stamp.sec * _NS + stamp.nanosec


def _unknown_keys(values: Mapping, allowed: frozenset, msg_type: str) -> None:
    bad = sorted(set(values) - allowed)
    raise InputError(f"{msg_type}: unknown flat value(s) {', '.join(map(repr, bad))}; "
                     f"allowed: {', '.join(sorted(allowed))}")


def _make_builders(ts) -> dict[str, Callable]:
    """Message builders ``(t_ns, values, frame_id) -> message`` per type (classes bound once)."""
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    Vector3 = T["geometry_msgs/msg/Vector3"]
    Vector3Stamped = T[VECTOR3_STAMPED]
    Wrench = T["geometry_msgs/msg/Wrench"]
    WrenchStamped = T[WRENCH_STAMPED]
    JointState = T[JOINT_STATE]
    Temperature = T[TEMPERATURE]
    Clock = T[CLOCK]
    String = T[STRING]
    DiagnosticArray = T[DIAGNOSTIC_ARRAY]
    DiagnosticStatus = T["diagnostic_msgs/msg/DiagnosticStatus"]
    KeyValue = T["diagnostic_msgs/msg/KeyValue"]
    f64 = np.float64
    empty = np.empty(0, dtype=f64)
    names = [_topics.SHAFT_JOINT_NAME]
    v3_keys = frozenset(("x", "y", "z"))
    js_keys = frozenset(("position", "velocity", "effort"))
    wr_keys = frozenset(("torque_z", "force_z"))
    te_keys = frozenset(("temperature", "variance"))
    levels = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}

    def header(t_ns, frame_id):
        sec, nsec = divmod(int(t_ns), _NS)
        return Header(Time(sec, nsec), frame_id)

    def vector3_stamped(t_ns, v, frame_id):
        if len(v) > 3 or not v3_keys.issuperset(v):
            _unknown_keys(v, v3_keys, VECTOR3_STAMPED)
        get = v.get
        return Vector3Stamped(header(t_ns, frame_id),
                              Vector3(float(get("x", 0.0)), float(get("y", 0.0)),
                                      float(get("z", 0.0))))

    def seq(value):
        if value is None:
            return empty
        if isinstance(value, (float, int, np.floating, np.integer)):
            return np.array((value,), dtype=f64)
        return np.asarray(value, dtype=f64).reshape(-1)

    def joint_state(t_ns, v, frame_id):
        if len(v) > 3 or not js_keys.issuperset(v):
            _unknown_keys(v, js_keys, JOINT_STATE)
        get = v.get
        return JointState(header(t_ns, frame_id), names, seq(get("position")),
                          seq(get("velocity")), seq(get("effort")))

    def wrench_stamped(t_ns, v, frame_id):
        if len(v) > 2 or not wr_keys.issuperset(v):
            _unknown_keys(v, wr_keys, WRENCH_STAMPED)
        get = v.get
        return WrenchStamped(header(t_ns, frame_id),
                             Wrench(Vector3(0.0, 0.0, float(get("force_z", 0.0))),
                                    Vector3(0.0, 0.0, float(get("torque_z", 0.0)))))

    def temperature(t_ns, v, frame_id):
        if not te_keys.issuperset(v):
            _unknown_keys(v, te_keys, TEMPERATURE)
        try:
            value = float(v["temperature"])
        except KeyError:
            raise InputError(f"{TEMPERATURE}: flat value 'temperature' is missing") from None
        return Temperature(header(t_ns, frame_id), value, float(v.get("variance", 0.0)))

    def clock(t_ns, v, frame_id):
        if v:
            _unknown_keys(v, frozenset(), CLOCK)
        sec, nsec = divmod(int(t_ns), _NS)
        return Clock(Time(sec, nsec))

    def string(t_ns, v, frame_id):
        data = v.get("data")
        if not isinstance(data, str):
            raise InputError(f"{STRING}: flat value 'data' must be a str, got {type(data).__name__}")
        return String(data)

    def status_msg(s):
        level = s.get("level", 0)
        if isinstance(level, str):
            if level.upper() not in levels:
                raise InputError(f"{DIAGNOSTIC_ARRAY}: status level {level!r}; "
                                 f"use 0..3 or {', '.join(levels)}")
            level = levels[level.upper()]
        level = int(level)
        if not 0 <= level <= 255:
            raise InputError(f"{DIAGNOSTIC_ARRAY}: status level {level} out of byte range")
        values = s.get("values") or {}
        if not isinstance(values, Mapping):
            raise InputError(f"{DIAGNOSTIC_ARRAY}: status 'values' must be a mapping str -> str")
        return DiagnosticStatus(level, str(s.get("name", "")), str(s.get("message", "")),
                                str(s.get("hardware_id", "")),
                                [KeyValue(str(k), str(x)) for k, x in values.items()])

    def diagnostic_array(t_ns, v, frame_id):
        status = v.get("status", [])
        if isinstance(status, Mapping):
            status = [status]
        return DiagnosticArray(header(t_ns, frame_id), [status_msg(s) for s in status])

    return {
        VECTOR3_STAMPED: vector3_stamped, JOINT_STATE: joint_state,
        WRENCH_STAMPED: wrench_stamped, TEMPERATURE: temperature, CLOCK: clock,
        STRING: string, DIAGNOSTIC_ARRAY: diagnostic_array,
    }


def _first(arr) -> float | None:
    return float(arr[0]) if len(arr) else None


def _parse_vector3_stamped(m):
    v = m.vector
    return _stamp_ns(m.header.stamp), {"x": v.x, "y": v.y, "z": v.z}


def _parse_joint_state(m):
    return _stamp_ns(m.header.stamp), {"position": _first(m.position),
                                       "velocity": _first(m.velocity),
                                       "effort": _first(m.effort)}


def _parse_wrench_stamped(m):
    w = m.wrench
    return _stamp_ns(m.header.stamp), {"torque_z": w.torque.z, "force_z": w.force.z}


def _parse_temperature(m):
    return _stamp_ns(m.header.stamp), {"temperature": m.temperature, "variance": m.variance}


def _parse_clock(m):
    return _stamp_ns(m.clock), {}


def _parse_string(m):
    return None, {"data": m.data}


def _parse_diagnostic_array(m):
    return _stamp_ns(m.header.stamp), {"status": [
        {"level": int(s.level), "name": s.name, "message": s.message,
         "hardware_id": s.hardware_id, "values": {kv.key: kv.value for kv in s.values}}
        for s in m.status]}


_PARSERS: dict[str, Callable[[Any], tuple[int | None, dict]]] = {
    VECTOR3_STAMPED: _parse_vector3_stamped, JOINT_STATE: _parse_joint_state,
    WRENCH_STAMPED: _parse_wrench_stamped, TEMPERATURE: _parse_temperature,
    CLOCK: _parse_clock, STRING: _parse_string, DIAGNOSTIC_ARRAY: _parse_diagnostic_array,
}

_SERIALIZERS: dict[str, Callable[[int, Mapping, str], bytes]] = {}
_ROSBAGS_SERIALIZERS: dict[str, Callable[[int, Mapping, str], bytes]] = {}


def _rosbags_serializer(msg_type: str) -> Callable[[int, Mapping, str], bytes]:
    """Reference serialiser: build the rosbags message object, serialise with its codegen."""
    fn = _ROSBAGS_SERIALIZERS.get(msg_type)
    if fn is not None:
        return fn
    ts = typestore()
    builders = _make_builders(ts)
    if msg_type not in builders:
        raise BagError(f"no flat-value mapping for message type {msg_type}; "
                       f"known: {', '.join(builders)}")
    build = builders[msg_type]
    msgdef = ts.get_msgdef(msg_type)
    getsize = msgdef.getsize_cdr
    ser = msgdef.serialize_cdr_le

    def serialize_rosbags(t_ns: int, values: Mapping, frame_id: str = "") -> bytes:
        msg = build(t_ns, values, frame_id)
        buf = bytearray(4 + getsize(0, msg, ts))
        buf[1] = 1  # little-endian CDR encapsulation 00 01 00 00
        ser(memoryview(buf)[4:], 0, msg, ts)
        return bytes(buf)

    _ROSBAGS_SERIALIZERS[msg_type] = serialize_rosbags
    return serialize_rosbags


# -- fixed CDR layouts ----------------------------------------------------------------------
# For the fixed-shape types (everything but String and DiagnosticArray) the CDR bytes of a
# message differ from those of any other with the same frame_id (and, for JointState, the
# same empty/non-empty arrays) only in the stamp and the float64 values. A layout records
# where those are; it is found by walking a message that rosbags serialised, so rosbags
# stays the reference: every fast encoder is checked byte for byte against rosbags when it
# is made, and the vectorised decoder is checked against rosbags on the first and last
# message of each batch. Anything unusual falls back to rosbags.

_LAYOUT_OPS: dict[str, tuple[tuple[str, str | None], ...]] = {
    VECTOR3_STAMPED: (("time", None), ("str", None), ("f64", "x"), ("f64", "y"), ("f64", "z")),
    WRENCH_STAMPED: (("time", None), ("str", None), ("f64", None), ("f64", None),
                     ("f64", "force_z"), ("f64", None), ("f64", None), ("f64", "torque_z")),
    TEMPERATURE: (("time", None), ("str", None), ("f64", "temperature"), ("f64", "variance")),
    CLOCK: (("time", None),),
    JOINT_STATE: (("time", None), ("str", None), ("seqstr", None), ("seqf64", "position"),
                  ("seqf64", "velocity"), ("seqf64", "effort")),
}
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_F64 = struct.Struct("<d")


@dataclasses.dataclass(frozen=True)
class _Layout:
    size: int
    time_offset: int
    consts: tuple[tuple[int, int], ...]   # (offset, size) byte runs equal in every message
    fields: tuple[tuple[str, int], ...]   # flat field -> offset of its (first) float64
    absent: tuple[str, ...]               # JointState fields whose array is empty


def _walk(msg_type: str, raw: bytes) -> _Layout | None:
    """Layout of a little-endian CDR message of a fixed-shape type, or None."""
    ops = _LAYOUT_OPS.get(msg_type)
    n = len(raw)
    if ops is None or n < 4 or raw[0] != 0 or raw[1] != 1:
        return None
    base, pos = 4, 0
    consts = [(0, 4)]
    fields: list[tuple[str, int]] = []
    absent: list[str] = []
    time_offset = -1

    def u32_at(p: int) -> int:
        if base + p + 4 > n:
            raise IndexError
        return _U32.unpack_from(raw, base + p)[0]

    try:
        for op, name in ops:
            if op == "time":
                pos = (pos + 3) & -4
                time_offset = base + pos
                pos += 8
            elif op == "str":
                pos = (pos + 3) & -4
                length = u32_at(pos)
                consts.append((base + pos, 4 + length))
                pos += 4 + length
            elif op == "seqstr":
                pos = (pos + 3) & -4
                count = u32_at(pos)
                consts.append((base + pos, 4))
                pos += 4
                for _ in range(count):
                    pos = (pos + 3) & -4
                    length = u32_at(pos)
                    consts.append((base + pos, 4 + length))
                    pos += 4 + length
            elif op == "f64":
                pos = (pos + 7) & -8
                if name is not None:
                    fields.append((name, base + pos))
                pos += 8
            elif op == "seqf64":
                pos = (pos + 3) & -4
                count = u32_at(pos)
                consts.append((base + pos, 4))
                pos += 4
                if count:
                    pos = (pos + 7) & -8
                    fields.append((name, base + pos))
                    pos += 8 * count
                else:
                    absent.append(name)
    except IndexError:
        return None
    # rosbags accepts up to 3 trailing padding bytes (rclpy adds some); nothing else
    if not 0 <= n - (base + pos) <= 3:
        return None
    return _Layout(n, time_offset, tuple(consts), tuple(fields), tuple(absent))


_PROBE = {"x": 1.25, "y": -2.5, "z": 3.75, "position": 4.5, "velocity": -5.125,
          "effort": 6.0625, "torque_z": -7.5, "force_z": 8.25, "temperature": 21.5,
          "variance": 0.125}


def _fast_encoder(msg_type: str, frame_id: str, present: tuple[bool, ...]):
    """Template-based encoder for one (type, frame_id, JointState presence), or None.

    The template is rosbags' serialisation of a message with all values 0; the encoder
    writes the stamp and the values into a copy. It is returned only if its output for a
    probe message equals rosbags' byte for byte.
    """
    ref = _rosbags_serializer(msg_type)
    keys = FIELDS[msg_type]
    if msg_type == JOINT_STATE:
        zeros = {k: (0.0 if p else None) for k, p in zip(keys, present)}
        probe = {k: (_PROBE[k] if p else None) for k, p in zip(keys, present)}
    else:
        zeros = {k: 0.0 for k in keys}
        probe = {k: _PROBE[k] for k in keys}
    template = ref(0, zeros, frame_id)
    layout = _walk(msg_type, template)
    if layout is None or layout.size != len(template):
        return None
    # one struct.pack call: constant byte runs of the template ("Ns"), the stamp ("iI") and
    # the float64 values ("d") in offset order; the call is generated once per layout
    pieces = sorted([(layout.time_offset, 8, "iI", "sec, nsec")]
                    + [(off, 8, "d", f"get({key!r}, 0.0)") for key, off in layout.fields])
    fmt, args, env, pos = ["<"], [], {}, 0
    for off, size, code, expr in pieces + [(len(template), 0, "", "")]:
        if off > pos:
            name = f"C{len(env)}"
            env[name] = template[pos:off]
            fmt.append(f"{off - pos}s")
            args.append(name)
        if code:
            fmt.append(code)
            args.append(expr)
        pos = off + size
    env["pack"] = struct.Struct("".join(fmt)).pack
    env["divmod"] = divmod
    src = ("def encode(t_ns, values):\n"
           f"    sec, nsec = divmod(t_ns, {_NS})\n"
           "    get = values.get\n"
           f"    return pack({', '.join(args)})\n")
    exec(src, env)  # noqa: S102 - generated from the layout above, no outside input
    encode = env["encode"]

    t_probe = 1_234_567_890_123
    try:
        ok = encode(t_probe, probe) == ref(t_probe, probe, frame_id)
    except Exception:
        ok = False
    return encode if ok else None


def serializer(msg_type: str) -> Callable[..., bytes]:
    """The cached serialiser ``f(t_ns, values, frame_id="") -> bytes`` for a message type.

    Fixed-shape types use a template checked byte for byte against rosbags when first
    made (see ``_fast_encoder``); String and DiagnosticArray, JointState arrays of more
    than one element and anything the check rejects go through rosbags' serialiser. Use
    it in hot loops to skip the key lookup of :func:`serialize`.

    Raises
    ------
    BagError
        If ``msg_type`` is not one of the flat-value types (see :data:`FIELDS`).
    """
    fn = _SERIALIZERS.get(msg_type)
    if fn is not None:
        return fn
    ref = _rosbags_serializer(msg_type)
    if msg_type not in _LAYOUT_OPS:
        _SERIALIZERS[msg_type] = ref
        return ref
    cache: dict[Any, Any] = {}
    keys = FIELDS[msg_type]
    allowed = frozenset(keys)
    nkeys = len(keys)
    is_js = msg_type == JOINT_STATE
    scalar = (float, int, np.floating, np.integer)

    def serialize_fast(t_ns: int, values: Mapping, frame_id: str = "") -> bytes:
        if len(values) > nkeys or not allowed.issuperset(values):
            _unknown_keys(values, allowed, msg_type)
        if is_js:
            get = values.get
            p, v, e = get("position"), get("velocity"), get("effort")
            if not ((p is None or isinstance(p, scalar)) and (v is None or isinstance(v, scalar))
                    and (e is None or isinstance(e, scalar))):
                return ref(t_ns, values, frame_id)
            ckey = (frame_id, p is not None, v is not None, e is not None)
        elif msg_type == TEMPERATURE and "temperature" not in values:
            return ref(t_ns, values, frame_id)  # raises the missing-value error
        else:
            ckey = frame_id
        enc = cache.get(ckey)
        if enc is None:
            present = ckey[1:] if is_js else ()
            enc = cache[ckey] = _fast_encoder(msg_type, frame_id, present) or False
        if enc is False:
            return ref(t_ns, values, frame_id)
        try:
            return enc(int(t_ns), values)
        except (struct.error, TypeError) as exc:
            # a non-number value or a stamp outside int32 seconds: say which
            raise InputError(f"{msg_type}: cannot serialise t_ns={t_ns!r}, values={dict(values)!r}: "
                             f"{exc}") from None

    _SERIALIZERS[msg_type] = serialize_fast
    return serialize_fast


_KEY_SERIALIZERS: dict[str, Callable[[int, Mapping, str], bytes]] = {}


def serialize(key: str, t_ns: int, values: Mapping[str, Any], frame_id: str = "") -> bytes:
    """CDR bytes of the message for topic ``key`` with header stamp ``t_ns``.

    Parameters
    ----------
    key : str
        Topic key in :mod:`drive_core.topics` (``"shaft"``, ``"phase_currents"``, ...).
    t_ns : int
        Header stamp [ns] (``Clock``: the clock value). Ignored for ``std_msgs/String``.
    values : dict
        Flat values of the message type (see the module docstring).
    frame_id : str
        Header ``frame_id``.

    Returns
    -------
    bytes
        Little-endian CDR with the 4-byte encapsulation header, byte-exact as rosbags,
        rclpy ``raw=True`` subscriptions and ``mcap_ros2`` read it.

    Raises
    ------
    KeyError
        Unknown topic key (names the known ones).
    InputError
        Unknown or malformed flat value.
    """
    fn = _KEY_SERIALIZERS.get(key)
    if fn is None:
        fn = _KEY_SERIALIZERS[key] = serializer(_topics.topic(key).msg_type)
    return fn(t_ns, values, frame_id)


def deserialize(msg_type: str, raw: bytes) -> tuple[int | None, dict]:
    """Decode CDR bytes into ``(t_ns, values)``.

    Parameters
    ----------
    msg_type : str
        ``pkg/msg/Type``.
    raw : bytes
        CDR bytes (with encapsulation header).

    Returns
    -------
    t_ns : int or None
        Header stamp (``Clock``: clock value); ``None`` for ``std_msgs/String``.
    values : dict
        Flat values; for ``JointState`` an empty array gives ``None``.

    Raises
    ------
    BagError
        Unknown message type or undecodable bytes.
    """
    parse = _PARSERS.get(msg_type)
    if parse is None:
        raise BagError(f"no flat-value mapping for message type {msg_type}; "
                       f"known: {', '.join(_PARSERS)}")
    try:
        msg = typestore().deserialize_cdr(raw, msg_type)
    except Exception as exc:  # rosbags SerdeError and struct errors
        raise BagError(f"cannot decode {msg_type} ({len(raw)} bytes): {exc}") from None
    return parse(msg)


# -- per-message decoding (the nodes' raw subscriptions) ------------------------------------

_DECODERS: dict[str, Callable[[bytes], tuple[int | None, dict]]] = {}


def _layout_decoder(msg_type: str, raw: bytes):
    """``decode(m) -> (t_ns, values) or None`` for messages with the constant runs of ``raw``,
    or None.

    ``decode(m)`` returns None unless ``m`` has the same size and constant byte runs
    (encapsulation, string lengths and contents, array counts) as ``raw``, so the same
    offsets hold; then it unpacks the stamp and the values with one precompiled ``struct``
    (the check and the unpacking are one generated function: this runs once per received
    sample). The decoder is kept only if it decodes ``raw`` exactly as rosbags does.
    """
    layout = _walk(msg_type, raw)
    if layout is None:
        return None
    size = layout.size
    consts = tuple((off, raw[off:off + width]) for off, width in layout.consts if width)
    pieces = sorted([(layout.time_offset, "iI", None)] + [(off, "d", key) for key, off in layout.fields])
    fmt, names, pos = ["<"], [], 0
    for off, code, key in pieces:
        if off > pos:
            fmt.append(f"{off - pos}x")
        fmt.append(code)
        if key is not None:
            names.append(key)
        pos = off + 8
    env = {"unpack": struct.Struct("".join(fmt)).unpack_from}
    test = [f"len(m) != {size}"]
    for i, (off, ref) in enumerate(consts):
        env[f"C{i}"] = ref
        test.append(f"m[{off}:{off + len(ref)}] != C{i}")
    vals = [f"v{i}" for i in range(len(names))]
    items = [f"{key!r}: {v}" for key, v in zip(names, vals)] + [f"{key!r}: None" for key in layout.absent]
    src = ("def decode(m):\n"
           f"    if {' or '.join(test)}:\n"
           "        return None\n"
           f"    sec, nsec{''.join(', ' + v for v in vals)} = unpack(m)\n"
           f"    return sec * {_NS} + nsec, {{{', '.join(items)}}}\n")
    exec(src, env)  # noqa: S102 - generated from the layout above, no outside input
    decode = env["decode"]

    try:
        ok = decode(raw) == _PARSERS[msg_type](typestore().deserialize_cdr(raw, msg_type))
    except Exception:
        ok = False
    # NaN != NaN: compare again through the bytes when the values carry NaN
    if not ok and decode(raw) is not None:
        t_fast, v_fast = decode(raw)
        t_ref, v_ref = _PARSERS[msg_type](typestore().deserialize_cdr(raw, msg_type))
        ok = t_fast == t_ref and v_fast.keys() == v_ref.keys() and all(
            (a is None and b is None) or (a is not None and b is not None
                                          and struct.pack("<d", a) == struct.pack("<d", b))
            for a, b in ((v_fast[k], v_ref[k]) for k in v_ref))
    return decode if ok else None


def decoder(msg_type: str) -> Callable[[bytes], tuple[int | None, dict]]:
    """The cached decoder ``f(raw) -> (t_ns, values)`` of one message type.

    Fixed-shape types decode through layouts learnt from the messages themselves (one per
    distinct frame_id / array shape, each checked against rosbags on the message it was
    learnt from); String, DiagnosticArray and anything unusual go through rosbags. Same
    results as :func:`deserialize`, at a few microseconds a message.

    Raises
    ------
    BagError
        Unknown message type or undecodable bytes.
    """
    fn = _DECODERS.get(msg_type)
    if fn is not None:
        return fn
    if msg_type not in _PARSERS:
        raise BagError(f"no flat-value mapping for message type {msg_type}; "
                       f"known: {', '.join(_PARSERS)}")
    if msg_type not in _LAYOUT_OPS:
        fn = functools.partial(deserialize, msg_type)
        _DECODERS[msg_type] = fn
        return fn
    known: list = []          # layout decoders, most recent first

    def decode_fast(raw: bytes) -> tuple[int | None, dict]:
        for decode in known:
            out = decode(raw)
            if out is not None:
                return out
        decode = _layout_decoder(msg_type, raw) if len(known) < 16 else None
        if decode is None:
            return deserialize(msg_type, raw)
        known.insert(0, decode)
        return decode(raw)

    _DECODERS[msg_type] = decode_fast
    return decode_fast
