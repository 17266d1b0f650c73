"""Bag input/output: flat values <-> CDR, rosbag2/MCAP writing and reading, CSV recordings.

Pure module (no rclpy): the nodes, the composed runner and the command line share it.

*Flat values* are the rig's common currency between nodes, the composed runner and the
bag tools: one small ``dict`` per message, keyed by field, per message type

============================== ===============================================================
message type                   flat values
============================== ===============================================================
geometry_msgs/Vector3Stamped   ``{"x", "y", "z"}`` (missing = 0)
sensor_msgs/JointState         ``{"position", "velocity", "effort"}``; one joint named
                               ``motor_shaft``; ``None`` or missing = empty array
geometry_msgs/WrenchStamped    ``{"torque_z", "force_z"}`` (the other four components 0)
sensor_msgs/Temperature        ``{"temperature", "variance"}`` (variance missing = 0)
rosgraph_msgs/Clock            ``{}`` (the time is the stamp)
std_msgs/String                ``{"data"}`` (no stamp)
diagnostic_msgs/DiagnosticArray ``{"status": [{"level", "name", "message", "hardware_id",
                               "values": {str: str}}, ...]}``
============================== ===============================================================

The header stamp (``Clock.clock``) is an integer number of nanoseconds ``t_ns``: the rig's
time base (``docs/architecture.md``). CDR bytes are made by the ``rosbags`` Jazzy typestore
(byte-exact, unlike ``rclpy.serialization.serialize_message``, see
``shared/design/ros-on-pypi.md``).

A bag is a rosbag2 directory (``metadata.yaml`` + one ``.mcap``, zstd chunk compression)
whose log time equals the header stamp (the rig contract). The experiment's description
(a mapping: ``machine`` = :meth:`drive_core.machines.MachineSpec.to_mapping`, controller
gains, scenario, seed, project version, ...) is stored twice: as one ``std_msgs/String``
message holding YAML on the ``description`` topic at ``t = 0``, and in ``metadata.yaml``
``custom_data`` under ``rig.description``.

Reading (:func:`read_bag`) gives numpy arrays per topic. A bag whose ``.mcap`` is truncated
(interrupted copy, full disk) or was never closed (killed recorder, no ``metadata.yaml``)
is salvaged by a tolerant MCAP scanner: what can be decoded is returned and a
:class:`BagWarning` lists the loss per topic. ``rosbags`` itself refuses such a file (its
MCAP reader checks the footer magic first: ``File end magic is invalid``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import struct
import sys
import warnings
import weakref
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import yaml

from drive_core import topics as _topics
from drive_core.yamlio import safe_load as _yaml_load
from drive_core.errors import BagError, ParameterError, RigError
from drive_core.machines import MACHINE_TYPES, MachineSpec, RecordingTiming, machine_from_mapping

#: sections of a machine mapping (the contract's sidecar keys, plus the rig's ``load``)
_SIDECAR_KEYS = ("machine", "parameters", "rated", "converter", "sensors", "load")

__all__ = [
    "BagWarning", "serialize", "deserialize", "serializer", "typestore", "BagWriter",
    "install_signal_close", "TopicData", "Recording", "read_bag", "read_description",
    "iter_raw", "read_csv", "inspect_bag", "inspect_csv", "resolve_topics",
    "SignalDiff", "CompareReport", "compare_recordings", "description_yaml",
    "CSV_COLUMNS", "DESCRIPTION_KEY", "NAMESPACE_KEY", "FIELDS",
]

#: ``metadata.yaml`` custom_data key holding the description YAML.
DESCRIPTION_KEY = "rig.description"
#: ``metadata.yaml`` custom_data key holding the namespace the bag was written under.
NAMESPACE_KEY = "rig.namespace"

from drive_core.cdr import (  # noqa: F401 - the codec lives in drive_core (the nodes share it)
    CLOCK, DIAGNOSTIC_ARRAY, FIELDS, JOINT_STATE, STRING, TEMPERATURE, VECTOR3_STAMPED,
    WRENCH_STAMPED, _LAYOUT_OPS, _NS, _OBJECT_FIELDS, _PARSERS, _rosbags_serializer, _walk,
    deserialize, serialize, serializer, typestore)

#: Contract CSV column -> (topic key, field) (``shared/design/rig-contract.md``).
#: ``id`` and ``iq`` have no topic; they are available through :meth:`Recording.column`.
CSV_COLUMNS: dict[str, tuple[str, str]] = {
    "ia": ("phase_currents", "x"), "ib": ("phase_currents", "y"), "ic": ("phase_currents", "z"),
    "va": ("phase_voltages", "x"), "vb": ("phase_voltages", "y"), "vc": ("phase_voltages", "z"),
    "va_ref": ("voltage_command", "x"), "vb_ref": ("voltage_command", "y"),
    "vc_ref": ("voltage_command", "z"),
    "theta_m": ("shaft", "position"), "omega_m": ("shaft", "velocity"),
    "torque_shaft": ("shaft", "effort"),
    "torque_load_cmd": ("load_torque_command", "torque_z"),
    "temp_stator": ("temperature_stator", "temperature"),
    "temp_rotor": ("temperature_rotor", "temperature"),
    "omega_ref": ("speed_reference", "velocity"),
}
_CSV_ONLY_COLUMNS = ("id", "iq")


class BagWarning(UserWarning):
    """A bag was read only in part (truncated or unclosed file); the message lists the loss."""


# ---------------------------------------------------------------------------------------
# description
# ---------------------------------------------------------------------------------------

def _plain(obj: Any, where: str = "description") -> Any:
    """Convert ``obj`` to YAML-safe builtins (numpy scalars/arrays, tuples, dataclasses)."""
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Mapping):
        return {str(k): _plain(v, f"{where}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "to_mapping"):
        return _plain(obj.to_mapping(), where)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _plain(dataclasses.asdict(obj), where)
    raise BagError(f"{where}: cannot store a {type(obj).__name__} in the bag description "
                   f"(use numbers, strings, lists and mappings)")


def description_yaml(description: Mapping[str, Any]) -> str:
    """YAML text of an experiment description (as stored in a bag)."""
    if not isinstance(description, Mapping):
        raise BagError(f"description must be a mapping, got {type(description).__name__}")
    return yaml.safe_dump(_plain(description), sort_keys=False, allow_unicode=True)


def _parse_description(text: str, source: str, notes: list[str]) -> dict:
    try:
        data = _yaml_load(text)
    except yaml.YAMLError as exc:
        notes.append(f"{source}: description is not valid YAML ({exc}); ignored")
        return {}
    if data is None:
        return {}
    if not isinstance(data, dict):
        notes.append(f"{source}: description is a {type(data).__name__}, not a mapping; ignored")
        return {}
    return data


# ---------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------

def _qos(transient_local: bool, depth: int):
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


class BagWriter:
    """Write a rosbag2 directory with MCAP storage (what every rig tool reads).

    Parameters
    ----------
    path : str or Path
        Bag directory to create; must not exist (a recording is never overwritten).
    description : dict or None
        Experiment description: by convention ``machine`` (a
        :meth:`~drive_core.machines.MachineSpec.to_mapping` mapping or the spec itself),
        ``controller`` (gains), ``scenario``, ``seed``, ``version``; any YAML-able mapping.
        Stored as one ``std_msgs/String`` YAML message on the ``description`` topic at
        ``t = 0`` and in ``metadata.yaml`` ``custom_data["rig.description"]``.
    namespace : str
        Rig namespace of the topic names (:func:`drive_core.topics.topic_name`); stored in
        ``custom_data["rig.namespace"]``.
    compression : bool
        zstd chunk compression (MCAP-level; readable by rosbags, ``mcap`` and rosbag2).

    Attributes
    ----------
    counts : dict[str, int]
        Messages written per topic name.
    path : Path

    Notes
    -----
    The log time of every message is its stamp ``t_ns`` (the contract). ``close()`` writes
    the MCAP summary and footer, then ``metadata.yaml`` atomically (rename), so after it
    returns the bag is complete whatever happens to the process. Used as a context manager
    the bag is closed (not discarded) also when the block raises, so a crashed experiment
    keeps its data; an unclosed writer is closed at interpreter exit or garbage
    collection. A process killed before ``close()`` leaves the ``.mcap`` without footer
    and no ``metadata.yaml``: :func:`read_bag` salvages it, losing at most the last
    unflushed chunk (rosbags buffers up to 1 MiB of uncompressed records in memory).
    Use :func:`install_signal_close` so SIGINT/SIGTERM close the bag.

    Raises
    ------
    BagError
        ``path`` exists, cannot be created, or the description cannot be stored.
    """

    def __init__(self, path: str | os.PathLike, description: Mapping[str, Any] | None = None,
                 namespace: str = _topics.DEFAULT_NAMESPACE, compression: bool = True):
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        self.path = Path(path)
        if not isinstance(namespace, str) or not namespace.startswith("/"):
            raise BagError(f"bag {self.path}: namespace must start with '/', got {namespace!r}")
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f"bag {self.path} already exists; choose a new output path "
                           f"(the rig never overwrites a recording)")
        self.namespace = namespace
        self.description = None if description is None else _plain(description)
        self.counts: dict[str, int] = {}
        self._conns: dict[str, Any] = {}
        self._busy = False
        self._deferred: list[Callable[[], None]] = []
        text = None if description is None else description_yaml(description)
        writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        if compression:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.set_custom_data(NAMESPACE_KEY, namespace)
        if text is not None:
            writer.set_custom_data(DESCRIPTION_KEY, text)
        try:
            writer.open()
        except Exception as exc:  # WriterError, OSError
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        self._writer = writer
        # close at interpreter exit / collection if nobody did (keeps a crashed run readable)
        self._finalizer = weakref.finalize(self, _close_quietly, writer)
        if text is not None:
            desc = _topics.topic("description")
            self.write_raw(desc.name(namespace), desc.msg_type, 0,
                           serialize("description", 0, {"data": text}))

    # -- writing -----------------------------------------------------------------------
    def _connection(self, topic_name: str, msg_type: str):
        writer = self._writer
        if writer is None:
            raise BagError(f"bag {self.path} is closed; cannot write {topic_name}")
        conn = self._conns.get(topic_name)
        if conn is not None:
            if conn.msgtype != msg_type:
                raise BagError(f"bag {self.path}: topic {topic_name} has type {conn.msgtype}, "
                               f"cannot write a {msg_type}")
            return conn
        is_desc = topic_name == _topics.topic_name("description", self.namespace)
        try:
            conn = writer.add_connection(
                topic_name, msg_type, typestore=typestore(),
                offered_qos_profiles=[_qos(is_desc, 1 if is_desc else 10000)])
        except Exception as exc:  # unknown type (TypesysError/KeyError), WriterError
            raise BagError(f"bag {self.path}: cannot add topic {topic_name} of type "
                           f"{msg_type}: {exc!r}") from None
        self._conns[topic_name] = conn
        self.counts[topic_name] = 0
        return conn

    def write_raw(self, topic_name: str, msg_type: str, t_ns: int, raw: bytes) -> None:
        """Write CDR bytes ``raw`` on ``topic_name`` with log time ``t_ns``.

        ``raw`` is written as is (bytes from an rclpy ``raw=True`` subscription or from
        :func:`serialize`); ``t_ns`` must be the message's stamp (the contract). For the
        description String use ``t_ns = 0``.
        """
        conn = self._conns.get(topic_name)
        if conn is None or conn.msgtype != msg_type or self._writer is None:
            conn = self._connection(topic_name, msg_type)
        t = int(t_ns)
        if t < 0:
            raise BagError(f"bag {self.path}: negative log time {t} ns on {topic_name}")
        self._busy = True
        try:
            self._writer.write(conn, t, raw)
            self.counts[topic_name] += 1
        finally:
            self._busy = False
            if self._deferred:
                self._run_deferred()

    def write(self, key: str, t_ns: int, values: Mapping[str, Any], frame_id: str = "") -> None:
        """Serialise flat ``values`` for topic ``key`` (stamp ``t_ns``) and write them."""
        t = _topics.topic(key)
        self.write_raw(t.name(self.namespace), t.msg_type, t_ns,
                       serialize(key, t_ns, values, frame_id))

    def set_custom_data(self, key: str, value: str) -> None:
        """Set ``metadata.yaml`` ``custom_data[key] = value`` (written by :meth:`close`)."""
        if self._writer is None:
            raise BagError(f"bag {self.path} is closed; cannot set custom_data {key!r}")
        if not isinstance(key, str) or not isinstance(value, str):
            raise BagError(f"bag {self.path}: custom_data key and value must be str, got "
                           f"{type(key).__name__} -> {type(value).__name__}")
        self._writer.set_custom_data(key, value)

    # -- closing -----------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._writer is None

    def close(self) -> None:
        """Finish the bag (summary, footer, ``metadata.yaml``). Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        self._finalizer.detach()
        self._busy = True
        try:
            writer.close()
        except Exception as exc:
            raise BagError(f"could not finish bag {self.path}: {exc}") from None
        finally:
            self._busy = False
            if self._deferred:
                self._run_deferred()

    def _run_deferred(self) -> None:
        jobs, self._deferred = self._deferred, []
        for job in jobs:
            job()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close()
        return False

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"BagWriter({str(self.path)!r}, {state}, {sum(self.counts.values())} messages)"


def _close_quietly(writer) -> None:
    try:
        writer.close()
    except Exception:
        pass


def install_signal_close(writer: BagWriter,
                         signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)
                         ) -> Callable[[], None]:
    """Close ``writer`` on SIGINT/SIGTERM, then chain the previous handler.

    The previous Python handler is called after the bag is closed (SIGINT's default raises
    ``KeyboardInterrupt``); a default disposition (``SIG_DFL``) is restored and the signal
    re-raised, so the process ends as it would have. A signal the process ignores
    (``SIG_IGN``, e.g. SIGINT inherited by a job started in the background of a
    non-interactive shell, or under ``nohup``) is left alone: it neither closes the bag nor
    stops the process, so recording goes on (closing the bag and then ignoring the signal
    would turn the next write into an error). A signal arriving in the middle of a write or
    of ``close()`` is handled when that finishes, so the file is never left half-written.

    Call it from the main thread. With the Jazzy rclpy wheels it works installed before
    or after ``rclpy.init()`` (measured: SIGINT during ``rclpy.spin`` closes the bag, then
    ``KeyboardInterrupt`` leaves ``spin``). A previous handler installed outside Python
    (seen as ``None`` by :func:`signal.getsignal`) cannot be chained from here.

    Returns
    -------
    callable
        ``restore()``: puts the previous handlers back.
    """
    previous: dict[int, Any] = {}

    def chain(signum, frame):
        prev = previous.get(signum)
        if callable(prev):
            prev(signum, frame)
        elif prev == signal.SIG_DFL:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    def handler(signum, frame):
        if writer._busy:
            writer._deferred.append(lambda: (writer.close(), chain(signum, frame)))
            return
        try:
            writer.close()
        finally:
            chain(signum, frame)

    try:
        for sig in signals:
            prev = signal.getsignal(sig)
            if prev == signal.SIG_IGN:
                continue   # ignored by this process: stays ignored (see above)
            previous[sig] = prev
            signal.signal(sig, handler)
    except ValueError as exc:  # not the main thread
        for sig, prev in previous.items():
            if prev is not None:
                signal.signal(sig, prev)
        raise RigError(f"install_signal_close must run in the main thread ({exc})") from None

    def restore() -> None:
        for sig, prev in previous.items():
            if signal.getsignal(sig) is handler:
                signal.signal(sig, prev if prev is not None else signal.SIG_DFL)

    return restore


# ---------------------------------------------------------------------------------------
# recordings in memory
# ---------------------------------------------------------------------------------------

class TopicData:
    """The samples of one topic: times and one array per flat-value field.

    Attributes
    ----------
    name, msg_type : str
    key : str or None
        :mod:`drive_core.topics` key if the topic is one of the rig's.
    t_ns : numpy.ndarray of int64
        Header stamps [ns] (log time where the message has no stamp).
    t : numpy.ndarray of float64
        ``t_ns`` in seconds.
    log_t_ns : numpy.ndarray of int64
        Bag log times [ns] (equal to ``t_ns`` in the rig's own bags).
    fields : dict[str, numpy.ndarray]
        Also reachable as attributes (``data.x``, ``data.velocity``); float64, NaN where
        a JointState array was empty; ``data``/``status`` are object arrays.
    """

    def __init__(self, name: str, msg_type: str, t_ns, fields: dict[str, np.ndarray],
                 key: str | None = None, log_t_ns=None):
        self.name = name
        self.msg_type = msg_type
        self.key = key
        self.t_ns = np.asarray(t_ns, dtype=np.int64)
        self.log_t_ns = self.t_ns if log_t_ns is None else np.asarray(log_t_ns, dtype=np.int64)
        self.t = self.t_ns / 1e9
        self.fields = fields

    def __getattr__(self, item: str):
        fields = self.__dict__.get("fields")
        if fields is not None and item in fields:
            return fields[item]
        if item.startswith("__") or fields is None:
            raise AttributeError(item)
        raise AttributeError(f"topic {self.__dict__.get('name')} ({self.__dict__.get('msg_type')}) "
                             f"has no field {item!r}; fields: {', '.join(fields) or 'none'}")

    def __getitem__(self, item: str) -> np.ndarray:
        return getattr(self, item)

    def __len__(self) -> int:
        return len(self.t_ns)

    def __repr__(self) -> str:
        span = f", t = {self.t[0]:.6g} .. {self.t[-1]:.6g} s" if len(self) else ""
        return (f"TopicData({self.name!r}, {self.msg_type}, {len(self)} samples{span}, "
                f"fields: {', '.join(self.fields)})")


class Recording:
    """A recording in memory (from a bag or a CSV): topics with numpy arrays.

    Attributes
    ----------
    path : Path
    source : str
        ``"bag"`` or ``"csv"``.
    topics : dict[str, int]
        Every topic name present with its message count (loaded or not).
    types : dict[str, str]
        Topic name -> message type.
    description : dict
        The experiment description (``{}`` if none); for a CSV ``{"machine": sidecar}``.
    custom_data : dict[str, str]
        ``metadata.yaml`` custom_data (bags).
    namespace : str
    columns : dict[str, numpy.ndarray]
        CSV columns (CSV recordings only, else ``{}``).
    warnings : list[str]
        What was lost or ignored on reading (also issued as :class:`BagWarning`).
    duration : float
        Last minus first stamp over the loaded topics except the description [s].
    """

    def __init__(self, path: Path, source: str, data: dict[str, TopicData],
                 counts: dict[str, int], types: dict[str, str], description: dict,
                 namespace: str = _topics.DEFAULT_NAMESPACE, notes: list[str] | None = None,
                 custom_data: dict[str, str] | None = None,
                 columns: dict[str, np.ndarray] | None = None,
                 machine: MachineSpec | None = None):
        self.path = Path(path)
        self.source = source
        self._data = data
        self.topics = dict(sorted(counts.items()))
        self.types = dict(types)
        self.description = description
        self.namespace = namespace
        self.warnings = list(notes or [])
        self.custom_data = dict(custom_data or {})
        self.columns = columns or {}
        self._machine = machine
        self._timing: RecordingTiming | None = None
        for t in _topics.TOPICS.values():
            name = t.name(namespace)
            if self.types.get(name, t.msg_type) != t.msg_type:
                self.warnings.append(f"topic {name} has type {self.types[name]}, not the "
                                     f"{t.msg_type} of the rig contract; not used as {t.key}")
        desc_name = _topics.topic_name("description", namespace)
        spans = [(d.t_ns[0], d.t_ns[-1]) for n, d in data.items() if len(d) and n != desc_name]
        if spans:
            self.start_ns = int(min(s for s, _ in spans))
            self.end_ns = int(max(e for _, e in spans))
        else:
            self.start_ns = self.end_ns = 0
        self.duration = (self.end_ns - self.start_ns) / 1e9

    # -- topic lookup ----------------------------------------------------------------------
    def name_of(self, key_or_name: str) -> str | None:
        """Topic name for a :mod:`drive_core.topics` key or a name; None if absent.

        A key is looked up under the recording's namespace, then (if that is absent) as the
        one topic whose name ends with the key's relative name (bags from another namespace).
        """
        if key_or_name.startswith("/"):
            return key_or_name if key_or_name in self.topics else None
        t = _topics.topic(key_or_name)
        name = t.name(self.namespace)
        if name in self.topics:
            # a topic of the contract's name but another type is not that signal
            return name if self.types.get(name, t.msg_type) == t.msg_type else None
        if t.absolute:
            return None
        tail = "/" + t.relative_name
        matches = [n for n in self.topics if n.endswith(tail) and self.types.get(n) == t.msg_type]
        return matches[0] if len(matches) == 1 else None

    def _expected_name(self, key_or_name: str) -> str:
        if key_or_name.startswith("/"):
            return key_or_name
        return _topics.topic_name(key_or_name, self.namespace)

    def has(self, key_or_name: str) -> bool:
        """True if the topic is present with at least one loaded sample."""
        name = self.name_of(key_or_name)
        return name is not None and name in self._data and len(self._data[name]) > 0

    def topic(self, key_or_name: str) -> TopicData:
        """Samples of a topic by :mod:`drive_core.topics` key or full name.

        Raises
        ------
        BagError
            Topic absent (lists those present), or present but not loaded / not decodable.
        """
        name = self.name_of(key_or_name)
        expected = self._expected_name(key_or_name)
        if name is None and expected in self.types and not key_or_name.startswith("/"):
            raise BagError(f"{self.source} {self.path}: topic {expected} has type "
                           f"{self.types[expected]}; the rig contract's type is "
                           f"{_topics.topic(key_or_name).msg_type}")
        if name is None:
            raise BagError(f"{self.source} {self.path} lacks topic "
                           f"{self._expected_name(key_or_name)}; it has: "
                           f"{', '.join(self.topics) or 'nothing'}")
        if name not in self._data:
            mtype = self.types.get(name, "?")
            if mtype not in _PARSERS:
                raise BagError(f"{self.source} {self.path}: topic {name} has type {mtype}, "
                               f"which bagio does not decode")
            raise BagError(f"{self.source} {self.path}: topic {name} was not loaded "
                           f"(read_bag(..., topics=[...]) left it out)")
        return self._data[name]

    def __contains__(self, key_or_name: str) -> bool:
        return self.has(key_or_name)

    def column(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """A contract CSV column (``ia``, ``omega_m``, ...) as ``(t [s], values)``.

        Works for both sources: a bag's column comes from its topic and field
        (:data:`CSV_COLUMNS`).

        Raises
        ------
        BagError
            The column (or its topic) is not in the recording.
        """
        if self.source == "csv":
            if name not in self.columns:
                raise BagError(f"csv {self.path} has no column {name!r}; it has: "
                               f"{', '.join(self.columns)}")
            return self.columns["t"], self.columns[name]
        if name not in CSV_COLUMNS:
            raise BagError(f"column {name!r} has no bag topic; columns with topics: "
                           f"{', '.join(CSV_COLUMNS)}")
        key, fieldname = CSV_COLUMNS[name]
        data = self.topic(key)
        return data.t, data.fields[fieldname]

    @property
    def machine(self) -> MachineSpec | None:
        """The machine of the description (``description["machine"]``), or None.

        Raises
        ------
        ParameterError
            The description names a machine that does not validate.
        """
        if self._machine is None:
            d = self.description if isinstance(self.description, dict) else {}
            m = d.get("machine")
            # a recorded machine: electrical parameters nobody measured may be absent
            if isinstance(m, Mapping) and "machine" in m:
                self._machine = machine_from_mapping({k: v for k, v in m.items() if k != "timing"},
                                                     f"{self.path}: description.machine", partial=True)
            elif isinstance(m, str) and m in MACHINE_TYPES and isinstance(d.get("parameters"), Mapping):
                # the description is itself a sidecar (contract "CSV recordings": machine,
                # parameters, rated, converter, sensors)
                side = {k: d[k] for k in _SIDECAR_KEYS if k in d}
                self._machine = machine_from_mapping(side, f"{self.path}: description", partial=True)
        return self._machine

    @property
    def timing(self) -> RecordingTiming:
        """What the sidecar / description says of the recording's timing (``timing:``; every
        field ``None`` where it says nothing)."""
        if self._timing is None:
            d = self.description if isinstance(self.description, dict) else {}
            m = d.get("machine")
            block = d.get("timing")
            if block is None and isinstance(m, Mapping):
                block = m.get("timing")
            self._timing = RecordingTiming.from_mapping(block if isinstance(block, Mapping) else None,
                                                        f"{self.path}: timing")
        return self._timing

    def __repr__(self) -> str:
        return (f"Recording({str(self.path)!r}, {self.source}, {len(self.topics)} topics, "
                f"{self.duration:.6g} s)")


def _columns_from(msg_type: str, values_list: list[dict]) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for f in FIELDS[msg_type]:
        if f in _OBJECT_FIELDS:
            arr = np.empty(len(values_list), dtype=object)
            arr[:] = [v[f] for v in values_list]
        else:
            nan = math.nan
            arr = np.array([nan if (x := v[f]) is None else x for v in values_list],
                           dtype=np.float64)
        out[f] = arr
    return out


def _key_of(name: str, namespace: str) -> str | None:
    for key, t in _topics.TOPICS.items():
        if t.name(namespace) == name:
            return key
    return None


def _decode_fast(msg_type: str, raws: list, deser: Callable[[Any, str], Any]):
    """Vectorised decode of a topic's messages through their CDR layouts, or None.

    Messages are grouped by size; each group's layout comes from its first message, every
    message's constant runs (lengths, frame_id, names, array counts) must equal those of
    that first one, and the first and last of each group must decode as rosbags decodes
    them. Otherwise None (the caller decodes message by message with rosbags).
    """
    n = len(raws)
    if msg_type not in _LAYOUT_OPS or n == 0:
        return None
    sizes = np.fromiter((len(r) for r in raws), dtype=np.int64, count=n)
    t_ns = np.empty(n, dtype=np.int64)
    out = {f: np.full(n, np.nan) for f in FIELDS[msg_type]}
    for size in np.unique(sizes):
        idx = np.flatnonzero(sizes == size)
        first = raws[idx[0]]
        layout = _walk(msg_type, first)
        if layout is None:
            return None
        size = int(size)
        buf = b"".join([raws[i] for i in idx]) if len(idx) < n else b"".join(raws)
        m = len(idx)
        table = np.frombuffer(buf, dtype=np.uint8).reshape(m, size)
        for off, width in layout.consts:
            if width and not (table[:, off:off + width] == table[0, off:off + width]).all():
                return None
        sec = np.ndarray((m,), dtype="<i4", buffer=buf, offset=layout.time_offset, strides=(size,))
        nsec = np.ndarray((m,), dtype="<u4", buffer=buf, offset=layout.time_offset + 4,
                          strides=(size,))
        t_ns[idx] = sec.astype(np.int64) * _NS + nsec.astype(np.int64)
        for key, off in layout.fields:
            out[key][idx] = np.ndarray((m,), dtype="<f8", buffer=buf, offset=off, strides=(size,))
        # spot check against rosbags
        parse = _PARSERS[msg_type]
        for j in {0, m - 1}:
            t_ref, v_ref = parse(deser(raws[idx[j]], msg_type))
            if t_ref != t_ns[idx[j]]:
                return None
            for key, x in v_ref.items():
                y = out[key][idx[j]]
                if not ((x is None and math.isnan(y)) or (x is not None and (x == y or (x != x and y != y)))):
                    return None
    return t_ns, out


def _joint_index(names: Sequence[str]) -> int | None:
    """Index of the contract's shaft joint in a JointState's names (None: ambiguous).

    ``["motor_shaft"]`` (the contract) or no names at all: 0; several names: the index of
    ``motor_shaft``, None if it is not among them; one other name: 0 (a note says so).
    """
    names = list(names)
    if _topics.SHAFT_JOINT_NAME in names:
        return names.index(_topics.SHAFT_JOINT_NAME)
    return 0 if len(names) <= 1 else None


def _decode_joint_state(name: str, log_ts: list[int], raws: list, deser: Callable[[Any, str], Any],
                        namespace: str, notes: list[str] | None) -> TopicData | None:
    """A JointState topic whose messages do not carry exactly ``["motor_shaft"]`` (the contract's
    ``name``): the ``motor_shaft`` element of every message; None if the contract's form is used
    (the caller decodes the first element, fast). Several joints without ``motor_shaft`` give NaN
    (and a note), rather than another joint's values."""
    if not raws:
        return None
    try:
        first = list(deser(raws[0], JOINT_STATE).name)
    except Exception:
        return None          # undecodable: the caller's decoder reports it
    if first in ([_topics.SHAFT_JOINT_NAME], []):
        return None
    idx = _joint_index(first)
    if idx == 0 and len(first) == 1:
        if notes is not None:
            notes.append(f"{name}: joint named {first[0]!r}, the contract names it "
                         f"{_topics.SHAFT_JOINT_NAME!r}; taken as the motor shaft")
        return None
    stamps, logs, cols = [], [], {f: [] for f in FIELDS[JOINT_STATE]}
    ambiguous = 0
    bad = 0
    for lt, raw in zip(log_ts, raws):
        try:
            m = deser(raw, JOINT_STATE)
        except Exception:
            bad += 1
            continue
        j = _joint_index(m.name)
        ambiguous += j is None
        stamps.append(m.header.stamp.sec * _NS + m.header.stamp.nanosec)
        logs.append(lt)
        for f in FIELDS[JOINT_STATE]:
            arr = getattr(m, f)
            cols[f].append(float(arr[j]) if j is not None and j < len(arr) else math.nan)
    if notes is not None:
        if bad:
            notes.append(f"{name}: {bad} undecodable message(s) skipped")
        if ambiguous:
            notes.append(f"{name}: {ambiguous} of {len(raws)} message(s) name joints {first} but not "
                         f"{_topics.SHAFT_JOINT_NAME!r} (the contract's name); their values are not used (NaN)")
        else:
            notes.append(f"{name}: joints {first}; the {_topics.SHAFT_JOINT_NAME!r} element is used")
    return TopicData(name, JOINT_STATE, np.array(stamps, dtype=np.int64),
                     {f: np.array(v, dtype=np.float64) for f, v in cols.items()},
                     key=_key_of(name, namespace), log_t_ns=np.array(logs, dtype=np.int64))


def _order_by_stamp(data: dict[str, TopicData], notes: list[str]) -> None:
    """The contract: log time = header stamp. A bag logged on arrival time is put in stamp
    order per topic (the stamps are the time base), with a note."""
    for name, d in data.items():
        if len(d) == 0 or np.array_equal(d.t_ns, d.log_t_ns):
            continue
        off = (d.log_t_ns - d.t_ns) / 1e9
        note = (f"{name}: log time differs from the header stamp by {off.min():.3g} .. {off.max():.3g} s "
                f"(the contract has them equal); the stamps are used")
        if (np.diff(d.t_ns) < 0).any():
            order = np.argsort(d.t_ns, kind="stable")
            d.t_ns, d.log_t_ns = d.t_ns[order], d.log_t_ns[order]
            d.t = d.t_ns / 1e9
            d.fields = {k: v[order] for k, v in d.fields.items()}
            note += ", in stamp order"
        notes.append(note)


def _decode_topic(name: str, msg_type: str, log_ts: list[int], raws: list,
                  deser: Callable[[Any, str], Any], namespace: str,
                  errors: list[str] | None = None, notes: list[str] | None = None) -> TopicData:
    """Decode one topic's raw messages into a :class:`TopicData` (errors -> BagError or list)."""
    if msg_type == JOINT_STATE:
        joints = _decode_joint_state(name, log_ts, raws, deser, namespace, notes)
        if joints is not None:
            return joints
    fast = _decode_fast(msg_type, raws, deser)
    if fast is not None:
        t_ns, cols = fast
        return TopicData(name, msg_type, t_ns, cols, key=_key_of(name, namespace),
                         log_t_ns=np.asarray(log_ts, dtype=np.int64))
    parse = _PARSERS[msg_type]
    stamps: list[int] = []
    values: list[dict] = []
    logs: list[int] = []
    bad = 0
    for i, (lt, raw) in enumerate(zip(log_ts, raws)):
        try:
            t, v = parse(deser(raw, msg_type))
        except Exception as exc:
            if errors is None:
                raise BagError(f"cannot decode message {i} of {name} ({msg_type}): {exc}") from None
            bad += 1
            continue
        stamps.append(lt if t is None else t)
        values.append(v)
        logs.append(lt)
    if bad and errors is not None:
        errors.append(f"{name}: {bad} undecodable message(s) skipped")
    return TopicData(name, msg_type, np.array(stamps, dtype=np.int64), _columns_from(msg_type, values),
                     key=_key_of(name, namespace), log_t_ns=np.array(logs, dtype=np.int64))


# ---------------------------------------------------------------------------------------
# reading bags
# ---------------------------------------------------------------------------------------

def _resolve_bag_dir(path: str | os.PathLike, recover: bool) -> tuple[Path, bool]:
    """Return (bag dir, has_metadata); raise BagError for paths that are no bag."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag {p} does not exist")
    if p.is_file():
        if p.suffix == ".mcap" and (p.parent / "metadata.yaml").exists():
            p = p.parent
        else:
            raise BagError(f"{p} is a file, not a rosbag2 directory (a directory with "
                           f"metadata.yaml and a .mcap)")
    if (p / "metadata.yaml").exists():
        return p, True
    if not list(p.glob("*.mcap")):
        raise BagError(f"{p} is not a rosbag2 directory: no metadata.yaml")
    if not recover:
        raise BagError(f"bag {p} has no metadata.yaml: the recording was not closed (the "
                       f"recorder was killed?); read it with recover=True to salvage it")
    return p, False


def _load_metadata(p: Path) -> dict:
    try:
        data = _yaml_load((p / "metadata.yaml").read_text())
        return data.get("rosbag2_bagfile_information", {}) or {}
    except Exception as exc:
        raise BagError(f"bag {p}: metadata.yaml is not readable ({exc})") from None


def _wanted_names(all_types: dict[str, str], namespace: str, topics_arg,
                  require) -> set[str] | None:
    """Names of the topics to load (None = all): ``topics_arg`` plus the required ones."""
    if topics_arg is None:
        return None
    probe = Recording(Path("."), "bag", {}, {n: 1 for n in all_types}, all_types, {}, namespace)
    names = {probe.name_of(k) for k in [*topics_arg, *require]}
    names.discard(None)
    return names


def _detect_namespace(names: Iterable[str], custom: Mapping[str, str], namespace: str | None) -> str:
    if namespace is not None:
        return namespace
    ns = custom.get(NAMESPACE_KEY) if custom else None
    if ns:
        return ns
    desc = _topics.topic("description")
    for n in names:
        if n.endswith("/" + desc.relative_name):
            return n[: -len(desc.relative_name) - 1] or "/"
    return _topics.DEFAULT_NAMESPACE


def read_bag(path: str | os.PathLike, topics: Sequence[str] | None = None,
             require: Sequence[str] = (), *, namespace: str | None = None,
             recover: bool = True) -> Recording:
    """Read a rosbag2 (MCAP) directory into numpy arrays per topic.

    Parameters
    ----------
    path : str or Path
        The bag directory (or its ``.mcap`` file).
    topics : list of str, optional
        Keys or names of the topics to decode (default: all the rig knows). The others are
        still listed in :attr:`Recording.topics`.
    require : list of str
        Keys or names that must be present with messages.
    namespace : str, optional
        Rig namespace; default: the bag's ``rig.namespace`` custom data, else inferred.
    recover : bool
        Salvage a truncated or unclosed ``.mcap`` (with a :class:`BagWarning` listing the
        loss) instead of raising.

    Returns
    -------
    Recording

    Raises
    ------
    BagError
        Path missing; not a rosbag2 directory; corrupt/truncated storage (with
        ``recover=False``, or nothing recoverable); a required topic missing.
    """
    p, has_meta = _resolve_bag_dir(path, recover)
    notes: list[str] = []
    if has_meta:
        try:
            result = _read_rosbags(p, topics, require, namespace)
        except _StorageError as exc:
            if not recover:
                raise BagError(f"bag {p} is truncated or corrupt: {exc} "
                               f"(read_bag(..., recover=True) salvages what it can)") from None
            notes.append(f"rosbags cannot read it ({exc}), salvaged with the tolerant MCAP scanner")
            result = _read_salvage(p, topics, require, namespace, notes)
    else:
        notes.append("no metadata.yaml: the recording was not closed")
        result = _read_salvage(p, topics, require, namespace, notes)
    if result.warnings:
        warnings.warn(f"bag {p}: " + "; ".join(result.warnings), BagWarning, stacklevel=2)
    return result


class _StorageError(Exception):
    """rosbags could not read the storage file (truncated, corrupt)."""


def read_description(path: str | os.PathLike) -> dict:
    """The experiment description of a bag (``{}`` if it has none), without reading the data.

    Taken from ``metadata.yaml`` ``custom_data["rig.description"]``, else from the
    description topic.

    Raises
    ------
    BagError
        As :func:`read_bag` (missing path, not a bag, unreadable).
    """
    p, has_meta = _resolve_bag_dir(path, recover=True)
    if has_meta:
        custom = _load_metadata(p).get("custom_data") or {}
        if custom.get(DESCRIPTION_KEY):
            notes: list[str] = []
            desc = _parse_description(custom[DESCRIPTION_KEY], "custom_data", notes)
            if not notes:
                return desc
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagWarning)
        return read_bag(p, topics=["description"]).description


def iter_raw(path: str | os.PathLike, names: Sequence[str] | None = None):
    """Iterate ``(topic_name, log_time_ns, raw_cdr)`` of a bag in log-time order.

    The bag is opened and checked before this returns (a :class:`BagError` comes at the
    call, not at the first ``next()``); the iterator reads lazily and closes the bag when
    exhausted. ``names`` are topic names or :mod:`drive_core.topics` keys; those absent
    from the bag are skipped (``None``: every topic). A truncated or unclosed bag is
    salvaged as :func:`read_bag` does, with a :class:`BagWarning`.
    """
    from rosbags.highlevel import AnyReader

    p, has_meta = _resolve_bag_dir(path, recover=True)
    storage_errors = _rosbags_errors()
    reader = None
    if has_meta:
        try:
            reader = AnyReader([p], default_typestore=typestore())
            reader.open()
        except storage_errors as exc:
            reader = None
            problem = _err_text(exc)
    else:
        problem = "no metadata.yaml: the recording was not closed"
    if reader is not None:
        types = {c.topic: c.msgtype for c in reader.connections}
        custom = dict(getattr(getattr(reader.readers[0].storage, "metadata", None), "custom",
                              None) or {})
        wanted = _wanted_names(types, _detect_namespace(types, custom, None), names, ())
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]

        def gen_rosbags():
            try:
                for conn, t, raw in (reader.messages(connections=conns) if conns else ()):
                    yield conn.topic, t, raw
            except storage_errors as exc:
                raise BagError(f"bag {p} is truncated or corrupt: {_err_text(exc)}") from None
            finally:
                try:
                    reader.close()
                except Exception:
                    pass

        return gen_rosbags()
    sv = _salvage(p)
    warnings.warn(f"bag {p}: {problem}; {sv.note}", BagWarning, stacklevel=2)
    wanted = _wanted_names(sv.types, _detect_namespace(sv.types, sv.custom, None), names, ())
    items = [(t, name, raw) for name, (_m, lts, raws) in sv.per_name.items()
             if wanted is None or name in wanted for t, raw in zip(lts, raws)]
    items.sort(key=lambda x: x[0])
    return ((name, t, raw) for t, name, raw in items)


def _read_rosbags(p: Path, topics_arg, require, namespace) -> Recording:
    from rosbags.highlevel import AnyReader

    storage_errors = _rosbags_errors()
    try:
        reader = AnyReader([p], default_typestore=typestore())
        reader.open()
    except storage_errors as exc:
        raise _StorageError(_err_text(exc)) from None
    try:
        types = {}
        counts: dict[str, int] = {}
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        meta = getattr(reader.readers[0].storage, "metadata", None)
        custom = dict(getattr(meta, "custom", None) or {})
        ns = _detect_namespace(types, custom, namespace)
        _check_required(p, counts, types, ns, require)
        wanted = _wanted_names(types, ns, topics_arg, require)
        decodable = {n for n, t in types.items() if t in _PARSERS}
        load = decodable if wanted is None else (wanted & decodable)
        conns = [c for c in reader.connections if c.topic in load]
        per: dict[str, tuple[list[int], list]] = {n: ([], []) for n in load}
        try:
            # (an empty connection list would mean "all" to rosbags)
            for conn, t, raw in (reader.messages(connections=conns) if conns else ()):
                lt, rs = per[conn.topic]
                lt.append(t)
                rs.append(raw)
        except storage_errors as exc:
            raise _StorageError(_err_text(exc)) from None
        deser = reader.typestore.deserialize_cdr
        notes: list[str] = []
        data = {n: _decode_topic(n, types[n], lt, rs, deser, ns, notes=notes) for n, (lt, rs) in per.items()}
        _order_by_stamp({n: d for n, d in data.items() if types[n] != STRING}, notes)
    finally:
        try:
            reader.close()
        except Exception:
            pass
    description = _description_from(p, data, custom, ns, notes)
    return Recording(p, "bag", data, counts, types, description, ns, notes, custom)


def _rosbags_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag2 import ReaderError
    from rosbags.serde import SerdeError

    errs: list[type[BaseException]] = [AnyReaderError, ReaderError, SerdeError, struct.error,
                                       OSError, EOFError, ValueError, KeyError, IndexError,
                                       AssertionError, TypeError]
    try:
        if sys.version_info >= (3, 14):
            from compression import zstd
        else:
            from backports import zstd
        errs.append(zstd.ZstdError)
    except ImportError:
        pass
    return tuple(errs)


def _err_text(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return text.splitlines()[0] if text else type(exc).__name__


def _check_required(p: Path, counts: dict[str, int], types: dict[str, str], ns: str,
                    require: Sequence[str]) -> None:
    present = {n: c for n, c in counts.items() if c > 0}
    probe = Recording(p, "bag", {}, present, types, {}, ns)
    for r in require:
        if probe.name_of(r) is None:
            raise BagError(f"bag {p} lacks required topic {probe._expected_name(r)}; it has: "
                           f"{', '.join(sorted(present)) or 'no messages'}")


def _description_from(p: Path, data: dict[str, TopicData], custom: Mapping[str, str], ns: str,
                      notes: list[str]) -> dict:
    name = _topics.topic_name("description", ns)
    d = data.get(name)
    if d is not None and len(d):
        return _parse_description(d.data[0], f"topic {name}", notes)
    if custom.get(DESCRIPTION_KEY):
        return _parse_description(custom[DESCRIPTION_KEY], "custom_data", notes)
    return {}


# -- salvage of truncated / unclosed MCAP files --------------------------------------------

_MAGIC = b"\x89MCAP0\r\n"


def _zstd():
    if sys.version_info >= (3, 14):
        from compression import zstd
    else:
        from backports import zstd
    return zstd


def _str_at(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise struct.error("string beyond record")
    return buf[pos:pos + n].decode(), pos + n


class _Scan:
    """Result of a tolerant MCAP scan."""

    def __init__(self):
        self.schemas: dict[int, tuple[str, str, str]] = {}   # id -> (name, encoding, data)
        self.channels: dict[int, tuple[int, str, str]] = {}  # id -> (schema id, topic, encoding)
        self.messages: list[tuple[int, int, bytes]] = []     # (channel id, log time, data)
        self.complete = False        # reached the end of the data section or the footer
        self.problem = ""            # first irregularity
        self.size = 0
        self.lost_chunks = 0


def _scan_records(buf: bytes, pos: int, end: int, scan: _Scan, top: bool) -> int:
    """Parse records in ``buf[pos:end]``; return the position where parsing stopped."""
    while pos < end:
        if pos + 9 > end:
            scan.problem = scan.problem or f"truncated record header at byte {pos}"
            return pos
        op = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        body = pos + 9
        if op == 0 or op > 0x0F:
            scan.problem = scan.problem or f"invalid record opcode 0x{op:02x} at byte {pos}"
            return pos
        if body + length > end:
            if top and op == 0x06:
                _scan_chunk(buf, body, end, scan, partial=True)
            scan.problem = scan.problem or (f"truncated record (opcode 0x{op:02x}) at byte {pos}: "
                                            f"{length} bytes announced, {end - body} present")
            return end
        try:
            if op == 0x03:
                (sid,) = struct.unpack_from("<H", buf, body)
                name, q = _str_at(buf, body + 2)
                enc, q = _str_at(buf, q)
                data, q = _str_at(buf, q)
                scan.schemas[sid] = (name, enc, data)
            elif op == 0x04:
                cid, sid = struct.unpack_from("<HH", buf, body)
                topic, q = _str_at(buf, body + 4)
                enc, q = _str_at(buf, q)
                scan.channels[cid] = (sid, topic, enc)
            elif op == 0x05:
                if length < 22:
                    raise struct.error(f"message record of {length} bytes")
                cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", buf, body)
                scan.messages.append((cid, log_time, bytes(buf[body + 22: body + length])))
            elif op == 0x06 and top:
                _scan_chunk(buf, body, body + length, scan, partial=False)
            elif op == 0x0F and top:   # DataEnd: every message record has been seen
                scan.complete = True
                return body + length
            elif op == 0x02:           # Footer
                scan.complete = True
                return body + length
        except (struct.error, UnicodeDecodeError) as exc:
            scan.problem = scan.problem or f"malformed record (opcode 0x{op:02x}) at byte {pos}: {exc}"
            return pos
        pos = body + length
    return pos


def _scan_chunk(buf: bytes, body: int, end: int, scan: _Scan, partial: bool) -> None:
    """Decode one chunk (possibly cut short) and scan the records it holds."""
    try:
        _start, _end, usize, _crc = struct.unpack_from("<QQQI", buf, body)
        compression, q = _str_at(buf, body + 28)
        (clen,) = struct.unpack_from("<Q", buf, q)
        q += 8
    except (struct.error, UnicodeDecodeError):
        scan.lost_chunks += 1
        return
    data = buf[q: min(q + clen, end)]
    try:
        if compression == "":
            records = bytes(data)
        elif compression == "zstd":
            dec = _zstd().ZstdDecompressor()
            records = dec.decompress(bytes(data))   # partial input gives complete blocks only
        elif compression == "lz4":
            import lz4.frame

            records = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data))
        else:
            scan.problem = scan.problem or f"unsupported chunk compression {compression!r}"
            scan.lost_chunks += 1
            return
    except Exception as exc:
        scan.problem = scan.problem or f"chunk at byte {body - 9} does not decompress ({exc})"
        scan.lost_chunks += 1
        return
    if not partial and len(records) != usize:
        scan.problem = scan.problem or f"chunk at byte {body - 9} has a size mismatch"
    saved = scan.problem
    _scan_records(records, 0, len(records), scan, top=False)
    if partial:
        scan.problem = saved  # a cut chunk ends in a cut record: expected, reported by the caller


def _scan_mcap(path: Path) -> _Scan:
    import mmap

    scan = _Scan()
    scan.size = path.stat().st_size
    if scan.size < 8:
        scan.problem = "empty or cut before the MCAP magic"
        return scan
    with path.open("rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        if buf[:8] != _MAGIC:
            scan.problem = "not an MCAP file (bad magic)"
            return scan
        _scan_records(buf, 8, len(buf), scan, top=True)
    return scan


def _salvage_typestore(scan: _Scan):
    """Jazzy typestore plus any type the file defines that Jazzy lacks."""
    ts = typestore()
    missing = {name: (enc, data) for name, enc, data in scan.schemas.values()
               if name not in ts.fielddefs}
    if not missing:
        return ts
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts2 = get_typestore(Stores.ROS2_JAZZY)
    for name, (enc, data) in missing.items():
        if enc == "ros2msg":
            try:
                ts2.register(get_types_from_msg(data.split("\n" + "=" * 80)[0], name))
            except Exception:
                pass
    return ts2


@dataclasses.dataclass
class _Salvaged:
    """Messages recovered from a bag's MCAP file(s) and what was lost."""

    per_name: dict[str, tuple[str, list[int], list[bytes]]]  # name -> (type, log times, raws)
    types: dict[str, str]
    counts: dict[str, int]
    custom: dict[str, str]
    typestore: Any
    note: str


def _salvage(p: Path) -> _Salvaged:
    """Scan a bag's MCAP file(s) tolerantly; BagError if nothing is recoverable."""
    meta = _load_metadata(p) if (p / "metadata.yaml").exists() else {}
    files = [p / f for f in meta.get("relative_file_paths", [])] or sorted(p.glob("*.mcap"))
    files = [f for f in files if f.suffix == ".mcap"]
    if not files:
        raise BagError(f"bag {p} is truncated or corrupt and has no .mcap file to salvage")
    topic_meta = meta.get("topics_with_message_count", []) or []
    expected_counts = {t["topic_metadata"]["name"]: int(t.get("message_count", 0)) for t in topic_meta}
    expected_types = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in topic_meta}

    per_name: dict[str, tuple[str, list[int], list[bytes]]] = {}
    problems = []
    all_complete = True
    ts = None
    for f in files:
        if not f.exists():
            problems.append(f"{f.name} is missing")
            all_complete = False
            continue
        scan = _scan_mcap(f)
        all_complete = all_complete and scan.complete
        if scan.problem:
            problems.append(f"{f.name} ({scan.size} bytes): {scan.problem}")
        elif not scan.complete:
            problems.append(f"{f.name} ({scan.size} bytes): ends without footer")
        ts = _salvage_typestore(scan)

        def type_of(sid: int, name: str) -> str:
            schema = scan.schemas.get(sid)
            return schema[0] if schema else expected_types.get(name, "")

        for sid, name, _enc in scan.channels.values():
            per_name.setdefault(name, (type_of(sid, name), [], []))
        for cid, log_time, data in scan.messages:
            ch = scan.channels.get(cid)
            if ch is not None:
                entry = per_name[ch[1]]
                entry[1].append(log_time)
                entry[2].append(data)
    types = {n: e[0] for n, e in per_name.items()}
    counts = {n: len(e[1]) for n, e in per_name.items()}
    for n, t in expected_types.items():
        types.setdefault(n, t)
        counts.setdefault(n, 0)
    recovered = sum(counts.values())
    if recovered == 0:
        raise BagError(f"bag {p} is truncated or corrupt and nothing could be recovered: "
                       f"{'; '.join(problems) or 'no messages'}")
    expected_total = sum(expected_counts.values()) if expected_counts else None
    last_t = max((max(lt) for _m, lt, _r in per_name.values() if lt), default=0)
    if all_complete and not problems and expected_total in (None, recovered):
        note = f"recovered all {recovered} messages"
    else:
        what = "truncated" if not all_complete else "corrupt"
        head = f"storage is {what}: {'; '.join(problems)}" if problems else f"storage is {what}"
        if expected_total is not None:
            losses = [f"{n} {expected_counts[n] - counts.get(n, 0)} of {expected_counts[n]}"
                      for n in sorted(expected_counts) if counts.get(n, 0) < expected_counts[n]]
            note = (f"{head}; recovered {recovered} of {expected_total} messages "
                    f"(up to log time {last_t / 1e9:.9g} s); lost: {', '.join(losses) or 'none'}")
        else:
            note = (f"{head}; recovered {recovered} messages up to log time {last_t / 1e9:.9g} s; "
                    f"what came after is lost (count unknown: no metadata.yaml)")
    return _Salvaged(per_name, types, counts, dict(meta.get("custom_data") or {}),
                     ts or typestore(), note)


def _read_salvage(p: Path, topics_arg, require, namespace, notes: list[str]) -> Recording:
    sv = _salvage(p)
    ns = _detect_namespace(sv.types, sv.custom, namespace)
    _check_required(p, sv.counts, sv.types, ns, require)
    wanted = _wanted_names(sv.types, ns, topics_arg, require)
    errors: list[str] = []
    data: dict[str, TopicData] = {}
    for n, (mtype, lts, raws) in sv.per_name.items():
        if mtype not in _PARSERS or (wanted is not None and n not in wanted):
            continue
        order = np.argsort(np.asarray(lts, dtype=np.int64), kind="stable")
        data[n] = _decode_topic(n, mtype, [lts[i] for i in order], [raws[i] for i in order],
                                sv.typestore.deserialize_cdr, ns, errors, notes=errors)
    _order_by_stamp({n: d for n, d in data.items() if d.msg_type != STRING}, errors)
    notes.append(sv.note)
    notes.extend(errors)
    description = _description_from(p, data, sv.custom, ns, notes)
    return Recording(p, "bag", data, sv.counts, sv.types, description, ns, notes, sv.custom)


# ---------------------------------------------------------------------------------------
# CSV recordings
# ---------------------------------------------------------------------------------------

def read_csv(path: str | os.PathLike, sidecar: str | os.PathLike | None = None) -> Recording:
    """Read a contract CSV recording and its sidecar ``<name>.yaml``.

    The result is a :class:`Recording` (``source = "csv"``) whose :attr:`~Recording.columns`
    are the CSV's columns and whose topics are built from the contract columns
    (:data:`CSV_COLUMNS`: ``ia`` -> ``phase_currents.x``, ``omega_m`` -> ``shaft.velocity``,
    ...) with only the fields whose columns are present. ``machine`` is the sidecar's
    :class:`~drive_core.machines.MachineSpec`; ``description = {"machine": <sidecar>}``.

    Raises
    ------
    BagError
        File or sidecar missing; no ``t`` column; duplicate column; empty; a value that is
        not a number, or NaN/inf (names the column and row); ``t`` not strictly increasing.
    ParameterError
        The sidecar is not valid YAML or its machine does not validate.
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f"csv {p} does not exist")
    side = Path(sidecar) if sidecar is not None else p.with_suffix(".yaml")
    if sidecar is None and not side.exists() and p.with_suffix(".yml").exists():
        side = p.with_suffix(".yml")
    if not side.exists():
        raise BagError(f"csv {p}: missing sidecar {side} (the contract requires <name>.yaml "
                       f"beside the CSV naming the machine and its parameters)")
    try:
        side_data = _yaml_load(side.read_text())
    except yaml.YAMLError as exc:
        raise ParameterError(f"{side}: not valid YAML ({exc})") from None
    if not isinstance(side_data, Mapping):
        raise ParameterError(f"{side}: a sidecar must be a mapping (machine, parameters, ...), "
                             f"got {type(side_data).__name__}")
    # the recording's timing is not the machine's (contract: sidecar "timing:")
    timing = RecordingTiming.from_mapping(side_data.get("timing"), f"{side}: timing")
    machine = machine_from_mapping({k: v for k, v in side_data.items() if k != "timing"}, str(side),
                                   partial=True)

    with p.open(newline="") as fh:
        header_line = fh.readline()
    names = [c.strip() for c in header_line.strip().split(",")]
    if not header_line.strip():
        raise BagError(f"csv {p} is empty (no header row)")
    if "t" not in names:
        raise BagError(f"csv {p} has no 't' column (time [s]); columns: {', '.join(names)}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise BagError(f"csv {p}: duplicate column(s) {', '.join(dup)}")
    if "" in names:
        raise BagError(f"csv {p}: empty column name in the header (column {names.index('') + 1})")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            table = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
        except ValueError:
            table = None
    if table is None:
        _csv_locate_error(p, names)  # raises with row and column
        raise BagError(f"csv {p}: not a table of numbers")
    if table.shape[0] == 0:
        raise BagError(f"csv {p} has no data rows")
    if table.shape[1] != len(names):
        raise BagError(f"csv {p}: {table.shape[1]} values per row but {len(names)} column names")
    finite = np.isfinite(table)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        what = "NaN" if np.isnan(table[row, col]) else "a non-finite value"
        raise BagError(f"csv {p}: column {names[col]} has {what} at data row {row + 1} "
                       f"(line {row + 2})")
    columns = {n: table[:, i].copy() for i, n in enumerate(names)}
    t = columns["t"]
    dt = np.diff(t)
    if len(dt) and not (dt > 0).all():
        i = int(np.argmax(dt <= 0))
        raise BagError(f"csv {p}: t must be strictly increasing; data row {i + 2} (line {i + 3}) "
                       f"has t = {t[i + 1]!r} after {t[i]!r}")
    notes = []
    unknown = [n for n in names if n != "t" and n not in CSV_COLUMNS and n not in _CSV_ONLY_COLUMNS]
    if unknown:
        notes.append(f"columns not in the contract (kept in .columns): {', '.join(unknown)}")
    if names[0] != "t":
        notes.append("'t' is not the first column (the contract puts it first)")

    t_ns = np.round(t * 1e9).astype(np.int64)
    ns = _topics.DEFAULT_NAMESPACE
    grouped: dict[str, dict[str, np.ndarray]] = {}
    for col, (key, fieldname) in CSV_COLUMNS.items():
        if col in columns:
            grouped.setdefault(key, {})[fieldname] = columns[col]
    data: dict[str, TopicData] = {}
    types: dict[str, str] = {}
    counts: dict[str, int] = {}
    for key, fields_ in grouped.items():
        tp = _topics.topic(key)
        name = tp.name(ns)
        data[name] = TopicData(name, tp.msg_type, t_ns, fields_, key=key)
        types[name] = tp.msg_type
        counts[name] = len(t)
    rec = Recording(p, "csv", data, counts, types, {"machine": side_data}, ns, notes,
                    columns=columns, machine=machine)
    rec._timing = timing
    return rec


def _csv_locate_error(p: Path, names: list[str]) -> None:
    import csv

    with p.open(newline="") as fh:
        reader = csv.reader(fh)
        next(reader, None)
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(names):
                raise BagError(f"csv {p}: line {line_no} has {len(row)} values, "
                               f"the header names {len(names)} columns")
            for name, cell in zip(names, row):
                try:
                    float(cell)
                except ValueError:
                    raise BagError(f"csv {p}: line {line_no}, column {name}: "
                                   f"{cell.strip()!r} is not a number") from None


# ---------------------------------------------------------------------------------------
# inspection and comparison
# ---------------------------------------------------------------------------------------

def _describe_machine(m: Any) -> str:
    if isinstance(m, Mapping):
        kind = m.get("machine", "?")
        name = m.get("name", "")
        params = m.get("parameters") or {}
        ptxt = ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                         for k, v in params.items()) if isinstance(params, Mapping) else ""
        return f"{kind} {name}".strip() + (f" ({ptxt})" if ptxt else "")
    return str(m)


def _describe_scenario(s: Any) -> str:
    if isinstance(s, Mapping):
        name = s.get("name") or s.get("type") or s.get("kind") or ""
        rest = ", ".join(f"{k}={v}" for k, v in s.items()
                         if k not in ("name", "type", "kind") and not isinstance(v, (Mapping, list)))
        return f"{name}" + (f" ({rest})" if rest else "") if name or rest else "(mapping)"
    return str(s)


def inspect_bag(path: str | os.PathLike) -> str:
    """Human-readable summary of a bag for ``rig inspect``.

    Duration, per-topic type, message count and rate, and the description's machine,
    scenario, seed and version. Salvaged bags say what was lost.

    Raises
    ------
    BagError
        As :func:`read_bag`.
    """
    if Path(path).suffix.lower() == ".csv" and Path(path).is_file():
        return inspect_csv(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagWarning)
        rec = read_bag(path, topics=["description"])
    p = rec.path
    rec.warnings.extend(_shaft_joint_notes(rec))
    spans = _topic_spans(rec)
    size = sum(f.stat().st_size for f in p.iterdir() if f.is_file())
    lines = [f"bag:       {p}  ({size / 1e6:.3g} MB, namespace {rec.namespace})"]
    # the description is logged at t = 0, which is not the start of a recording stamped
    # with a real rig's clock
    data_spans = [v for n, v in spans.items() if n != _topics.topic_name("description", rec.namespace)]
    if data_spans:
        t0 = min(s[0] for s in data_spans)
        t1 = max(s[1] for s in data_spans)
        lines.append(f"duration:  {(t1 - t0) / 1e9:.6g} s  (t = {t0 / 1e9:.16g} .. {t1 / 1e9:.16g} s), "
                     f"{sum(rec.topics.values())} messages")
    d = rec.description
    if d:
        try:
            spec = rec.machine
        except ParameterError as exc:
            spec = None
            lines.append(f"machine:   does not validate: {exc}")
        if spec is not None and not isinstance(d.get("machine"), Mapping):
            lines.append(f"machine:   {_describe_machine(spec.to_mapping())}")
        elif spec is not None or "machine" not in d:
            lines.append(f"machine:   {_describe_machine(d['machine'])}" if "machine" in d
                         else "machine:   (not in the description)")
        if "scenario" in d:
            lines.append(f"scenario:  {_describe_scenario(d['scenario'])}")
        extra = [f"{k}: {d[k]}" for k in ("seed", "version") if k in d]
        if extra:
            lines.append("           " + ", ".join(extra))
        others = [k for k in d if k not in ("machine", "scenario", "seed", "version")]
        if others:
            lines.append(f"described: {', '.join(map(str, others))}")
    else:
        lines.append(f"machine:   (no description in the bag: neither a std_msgs/String YAML on "
                     f"{_topics.topic_name('description', rec.namespace)} nor metadata.yaml "
                     f"custom_data {DESCRIPTION_KEY!r}; rig diagnose needs --model FILE)")
    lines.append("topics:")
    width = max((len(n) for n in rec.topics), default=10)
    twidth = max((len(t) for t in rec.types.values()), default=10)
    for name, count in rec.topics.items():
        rate = ""
        if name in spans and count > 1 and spans[name][1] > spans[name][0]:
            rate = f"{(count - 1) / ((spans[name][1] - spans[name][0]) / 1e9):10.6g} Hz"
        lines.append(f"  {name:<{width}}  {rec.types.get(name, '?'):<{twidth}}  "
                     f"{count:>9d} msgs  {rate}")
    for note in rec.warnings:
        lines.append(f"warning:   {note}")
    return "\n".join(lines)


def _shaft_joint_notes(rec: Recording) -> list[str]:
    """What :func:`read_bag` would say about the shaft's joint names, from its first message."""
    name = rec.name_of("shaft")
    if name is None or not rec.topics.get(name):
        return []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BagWarning)
            it = iter_raw(rec.path, [name])
            _n, t_ns, raw = next(iter(it))
            it.close() if hasattr(it, "close") else None
        notes: list[str] = []
        _decode_joint_state(name, [t_ns], [raw], typestore().deserialize_cdr, rec.namespace, notes)
        return notes
    except Exception:  # undecodable: read_bag says so when the data is read
        return []


#: units of the contract's CSV columns (``shared/design/rig-contract.md``, "CSV recordings")
CSV_UNITS: dict[str, str] = {
    "t": "s", "ia": "A", "ib": "A", "ic": "A", "id": "A", "iq": "A", "va": "V", "vb": "V", "vc": "V",
    "va_ref": "V", "vb_ref": "V", "vc_ref": "V", "theta_m": "rad", "omega_m": "rad/s",
    "torque_shaft": "N m", "torque_load_cmd": "N m", "temp_stator": "degC", "temp_rotor": "degC",
    "omega_ref": "rad/s",
}


def inspect_csv(path: str | os.PathLike) -> str:
    """Human-readable summary of a contract CSV recording and its sidecar (``rig inspect``).

    Rows, duration and sample period, the columns with their contract units (columns not
    in the contract flagged), and the sidecar's machine.

    Raises
    ------
    BagError, ParameterError
        As :func:`read_csv` (missing sidecar, missing ``t``, bad values, bad sidecar key).
    """
    rec = read_csv(path)
    t = rec.columns["t"]
    lines = [f"csv:       {rec.path}  ({rec.path.stat().st_size / 1e6:.3g} MB, {len(t)} rows)"]
    if len(t) > 1:
        dt = np.diff(t)
        lines.append(f"duration:  {t[-1] - t[0]:.6g} s  (t = {t[0]:.6g} .. {t[-1]:.6g} s), period "
                     f"{np.median(dt):.6g} s (min {dt.min():.6g}, max {dt.max():.6g})")
    lines.append(f"machine:   {_describe_machine(rec.description['machine'])}  (sidecar)")
    lines.append("columns:")
    for name, x in rec.columns.items():
        unit = CSV_UNITS.get(name)
        what = f"[{unit}]" if unit else "(not a contract column)"
        lines.append(f"  {name:<16} {what:<24} min {np.min(x):11.5g}  max {np.max(x):11.5g}")
    missing = [c for c in CSV_UNITS if c not in rec.columns]
    if missing:
        lines.append(f"absent:    {', '.join(missing)}")
    for note in rec.warnings:
        lines.append(f"warning:   {note}")
    return "\n".join(lines)


def _topic_spans(rec: Recording) -> dict[str, tuple[int, int]]:
    """First and last log time per topic, by scanning (not decoding) the bag."""
    spans: dict[str, list[int]] = {}
    try:
        from rosbags.highlevel import AnyReader

        with AnyReader([rec.path], default_typestore=typestore()) as reader:
            for conn, t, _raw in reader.messages():
                s = spans.get(conn.topic)
                if s is None:
                    spans[conn.topic] = [t, t]
                else:
                    if t < s[0]:
                        s[0] = t
                    if t > s[1]:
                        s[1] = t
    except Exception:
        # salvaged bag: use what read_bag recovered (all topics, decoded)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BagWarning)
            full = read_bag(rec.path)
        for name in full.topics:
            if name in full._data and len(full._data[name]):
                d = full._data[name]
                spans[name] = [int(d.log_t_ns.min()), int(d.log_t_ns.max())]
    return {k: (v[0], v[1]) for k, v in spans.items()}


@dataclasses.dataclass
class SignalDiff:
    """Comparison of one signal (topic key + field) of two recordings, aligned by stamp."""

    key: str
    field: str
    n_a: int
    n_b: int
    n_common: int
    max_abs_diff: float
    t_at_max: float
    tolerance: float
    ok: bool
    note: str = ""

    @property
    def name(self) -> str:
        return f"{self.key}.{self.field}"


@dataclasses.dataclass
class CompareReport:
    """Per-signal differences between two recordings (see :func:`compare_recordings`)."""

    signals: list[SignalDiff]

    @property
    def ok(self) -> bool:
        """True if every signal is within its tolerance with matching stamps."""
        return all(s.ok for s in self.signals)

    @property
    def max_abs_diff(self) -> dict[str, float]:
        return {s.name: s.max_abs_diff for s in self.signals}

    def __getitem__(self, name: str) -> SignalDiff:
        for s in self.signals:
            if s.name == name:
                return s
        raise KeyError(f"no signal {name!r} in the report; signals: "
                       f"{', '.join(s.name for s in self.signals)}")

    def __str__(self) -> str:
        w = max((len(s.name) for s in self.signals), default=6)
        rows = [f"{'signal':<{w}}  {'common':>8} {'only a':>7} {'only b':>7} "
                f"{'max |a-b|':>11} {'at t [s]':>10} {'tol':>9}  ok"]
        for s in self.signals:
            rows.append(f"{s.name:<{w}}  {s.n_common:>8d} {s.n_a - s.n_common:>7d} "
                        f"{s.n_b - s.n_common:>7d} {s.max_abs_diff:>11.4g} {s.t_at_max:>10.6g} "
                        f"{s.tolerance:>9.3g}  {'yes' if s.ok else 'NO'}"
                        + (f"  ({s.note})" if s.note else ""))
        return "\n".join(rows)


def _keys_fields(spec) -> list[tuple[str, str]]:
    if isinstance(spec, Mapping):
        out = []
        for key, fields_ in spec.items():
            if isinstance(fields_, str):
                fields_ = [fields_]
            out.extend((key, f) for f in fields_)
        return out
    out = []
    for item in spec:
        if isinstance(item, str):
            key, sep, f = item.rpartition(".")
            if not sep:
                raise ValueError(f"signal {item!r}: write 'key.field' (e.g. 'shaft.velocity')")
            out.append((key, f))
        else:
            key, f = item
            out.append((key, f))
    return out


def compare_recordings(a: Recording, b: Recording, keys_fields, tolerance: float | Mapping[str, float] = 0.0,
                       *, allow_missing: bool = False) -> CompareReport:
    """Maximum absolute difference per signal between two recordings, aligned by stamp.

    Parameters
    ----------
    a, b : Recording
    keys_fields : mapping or iterable
        ``{"shaft": ["velocity", "position"], ...}``, ``[("shaft", "velocity"), ...]`` or
        ``["shaft.velocity", ...]``; keys are :mod:`drive_core.topics` keys or topic names.
    tolerance : float or mapping
        Allowed max abs difference, one for all or per ``"key.field"`` (default 0).
    allow_missing : bool
        If False (default) a stamp present in one recording only fails the signal.

    Returns
    -------
    CompareReport
        ``.ok``, ``.signals`` (:class:`SignalDiff`), ``str()`` gives a table.
        NaN equals NaN; NaN against a number counts as an infinite difference.
    """
    out = []
    for key, f in _keys_fields(keys_fields):
        name = f"{key}.{f}"
        tol = float(tolerance.get(name, 0.0) if isinstance(tolerance, Mapping) else tolerance)
        missing = [r.path for r in (a, b) if not r.has(key)]
        if missing:
            out.append(SignalDiff(key, f, 0, 0, 0, math.inf, math.nan, tol, False,
                                  f"topic missing in {', '.join(map(str, missing))}"))
            continue
        da, db = a.topic(key), b.topic(key)
        if f not in da.fields or f not in db.fields:
            out.append(SignalDiff(key, f, len(da), len(db), 0, math.inf, math.nan, tol, False,
                                  f"no field {f!r}"))
            continue
        common, ia, ib = np.intersect1d(da.t_ns, db.t_ns, assume_unique=False, return_indices=True)
        note = ""
        if len(np.unique(da.t_ns)) != len(da) or len(np.unique(db.t_ns)) != len(db):
            note = "repeated stamps (first of each compared)"
        xa = np.asarray(da.fields[f][ia], dtype=np.float64)
        xb = np.asarray(db.fields[f][ib], dtype=np.float64)
        both_nan = np.isnan(xa) & np.isnan(xb)
        diff = np.abs(xa - xb)
        diff[both_nan] = 0.0
        diff[np.isnan(diff)] = math.inf
        if len(diff):
            i = int(np.argmax(diff))
            mx, tmax = float(diff[i]), common[i] / 1e9
        else:
            mx, tmax = math.inf, math.nan
            note = note or "no common stamps"
        ok = bool(len(diff)) and mx <= tol
        if not allow_missing and (len(common) != len(da) or len(common) != len(db)):
            ok = False
            note = note or "stamps differ"
        out.append(SignalDiff(key, f, len(da), len(db), len(common), mx, tmax, tol, ok, note))
    return CompareReport(out)


def resolve_topics(path: str | os.PathLike, keys: Iterable[str]) -> dict[str, str | None]:
    """The names under which a bag holds the topics ``keys`` (from its metadata, nothing decoded).

    A bag from elsewhere may use another namespace than ``/rig`` (the contract makes it
    configurable): each :mod:`drive_core.topics` key is looked up as :meth:`Recording.name_of`
    does (the bag's namespace, else the one topic ending in the key's relative name with the
    contract's type). None: absent, without messages, or of another type. A bag without
    ``metadata.yaml`` is scanned (:func:`read_bag`'s salvage).

    Raises
    ------
    BagError
        Not a bag; nothing recoverable.
    """
    p, has_meta = _resolve_bag_dir(path, recover=True)
    if has_meta:
        info = _load_metadata(p)
        types: dict[str, str] = {}
        counts: dict[str, int] = {}
        for entry in info.get("topics_with_message_count", []) or []:
            meta = entry.get("topic_metadata", {}) or {}
            name = meta.get("name", "?")
            types[name] = meta.get("type", "")
            counts[name] = counts.get(name, 0) + int(entry.get("message_count", 0))
        custom = dict(info.get("custom_data") or {})
    else:
        sv = _salvage(p)
        types, counts, custom = sv.types, sv.counts, sv.custom
    ns = _detect_namespace(types, custom, None)
    present = {n: c for n, c in counts.items() if c > 0}
    probe = Recording(p, "bag", {}, present, {n: types[n] for n in present}, {}, ns)
    return {k: probe.name_of(k) for k in keys}


def bag_topics(path: str | os.PathLike) -> dict[str, int]:
    """Topic names and message counts of a bag, from its metadata (nothing is decoded)."""
    p, has_meta = _resolve_bag_dir(path, recover=True)
    if not has_meta:
        raise BagError(f"bag {p} has no metadata.yaml (unclosed recording?): "
                       f"read it with read_bag(), which salvages what it can")
    info = _load_metadata(p)
    out = {}
    for entry in info.get("topics_with_message_count", []) or []:
        meta = entry.get("topic_metadata", {})
        out[meta.get("name", "?")] = int(entry.get("message_count", 0))
    return out
