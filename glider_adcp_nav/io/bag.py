"""Dive bags: DiveRecord <-> rosbag2 (MCAP storage), with rosbags + mcap only (no rclpy).

Layout (docs/topics.md): the five input topics under an optional namespace
(``/sg171/adcp/ensemble`` ...), one message per sample, bag timestamp = header stamp =
measurement time (integer ns). `DiveRecord.metadata` is stored in the bag's
``custom_data`` (metadata.yaml) and read back.

Pressure <-> depth: the bag carries absolute pressure (sensor_msgs/FluidPressure, Pa),
sea pressure + the offset in ``custom_data`` ``glider_adcp_nav.pressure_offset_pa`` (one
standard atmosphere; a bag of this package without that key is from before the
contract said absolute and carries sea pressure; a bag from elsewhere is taken as
absolute with one standard atmosphere, or pass `pressure_offset_pa`); depth uses
UNESCO 1983 at the latitude of the *first GPS fix in the bag* (earliest stamp among the
fixes that convert), or `FALLBACK_LATITUDE_DEG` when the bag has no fix. The writer
applies the same rule to the record's fixes, so a write/read round trip is exact. (The
latitude changes gravity by at most 0.53 % pole to equator; a dive moves a few km, so
one latitude per dive costs < 1e-5 relative depth error.)

Reading never crashes on a bad message: messages that fail to decode or convert are
counted by reason in the returned Counter (``"<stream>/<reason>"``, reasons from
`msg_adapters.REASONS` plus ``undecodable``, ``wrong_msgtype``, ``duplicate``,
``reordered``). Messages are decoded vectorised where their layout allows
(`msg_adapters.bulk`: the same samples and counts as one message at a time). A bag
cut short (a recorder killed: no MCAP footer or summary, maybe no metadata.yaml) is
recovered by streaming the MCAP file record by record: every complete
message is kept, a `TruncatedBagWarning` says "truncated: N recovered" and the count is
``"bag/truncated_recovered"``. A missing or unreadable bag raises `DataFileError`.

`BagRecorder` (the recorder node's sink) is crash-safe: it closes the MCAP chunk and
flushes the file at least every `flush_period_s`, and keeps a provisional metadata.yaml
up to date from the start (replaced by the final one on close), so kill -9 loses at most
the last period and leaves a bag the reader recovers.
"""

from __future__ import annotations

import os
import shutil
import time
import warnings
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from msg_adapters import INPUT_STREAMS, TOPICS, MessageAdapterError, topic_name
from msg_adapters import bag as adapters
from msg_adapters.convert import STANDARD_ATMOSPHERE_PA, time_ns_from_time_s

from ..dive import DiveRecord
from ..errors import DataFileError, GliderAdcpNavError

#: Latitude (deg) for pressure <-> depth when a bag holds no GPS fix: mid-latitude
#: gravity, within 0.27 % of the true value anywhere.
FALLBACK_LATITUDE_DEG = 45.0

_STREAM_TOPICS = {stream: name for name, stream in INPUT_STREAMS.items()}


def pressure_latitude_deg(gps_fixes) -> float:
    """The latitude used for pressure <-> depth: the earliest fix's, else the fallback."""
    fixes = sorted(gps_fixes, key=lambda f: f.time_s)
    return fixes[0].latitude_deg if fixes else FALLBACK_LATITUDE_DEG


def _writer(path: Path) -> Writer:
    if path.exists():
        raise DataFileError(path, "bag path already exists; remove it or choose another")
    try:
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
    except Exception as exc:  # rosbags WriterError, OSError
        raise DataFileError(path, f"cannot create bag: {exc}") from exc
    return writer


def write_dive_bag(record: DiveRecord, path, *, namespace: str = "") -> None:
    """Write `record` as an MCAP rosbag2 directory at `path` (which must not exist)."""
    path = Path(path)
    latitude = pressure_latitude_deg(record.gps_fixes)
    builders = {
        "ensembles": adapters.ensemble_to_msg,
        "attitudes": adapters.attitude_to_msg,
        "depths": lambda d: adapters.depth_to_msg(d, latitude,
                                                  pressure_offset_pa=STANDARD_ATMOSPHERE_PA),
        "ttw": adapters.ttw_to_msg,
        "gps_fixes": adapters.gps_fix_to_msg,
    }
    writer = _writer(path)
    try:
        connections = {}
        for stream, name in _STREAM_TOPICS.items():
            connections[stream] = writer.add_connection(
                topic_name(name, namespace), TOPICS[name].msgtype,
                typestore=adapters.TYPESTORE, offered_qos_profiles=[adapters.bag_qos(name)])
        for key, value in record.metadata.items():
            writer.set_custom_data(str(key), str(value))
        writer.set_custom_data("glider_adcp_nav.pressure_latitude_deg", repr(latitude))
        writer.set_custom_data(PRESSURE_OFFSET_KEY, repr(STANDARD_ATMOSPHERE_PA))
        for time_s, stream, sample in record.iter_samples():
            msg = builders[stream](sample)
            writer.write(connections[stream], time_ns_from_time_s(time_s),
                         adapters.serialize(msg))
    except BaseException:
        # Leave no half-written bag behind (the path did not exist before).
        writer.close()
        shutil.rmtree(path, ignore_errors=True)
        raise
    writer.close()


class TruncatedBagWarning(UserWarning):
    """A bag was cut short; its complete messages were recovered."""


def _mcap_file(path: Path) -> Path | None:
    if path.is_file() and path.suffix == ".mcap":
        return path
    files = sorted(path.glob("*.mcap")) if path.is_dir() else []
    return files[0] if len(files) == 1 else None


def recover_mcap(path) -> tuple[list[tuple[str, str, int, bytes]], bool]:
    """Every complete message of an MCAP file (or a bag directory holding one), read as a
    stream without its summary: ([(topic, msgtype, log time ns, CDR bytes)], complete),
    complete = the file ended with its footer. Stops at the first incomplete record."""
    from mcap.records import Channel, Footer, Message, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    file = _mcap_file(path)
    if file is None:
        raise DataFileError(path, "no MCAP file to recover")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    out: list[tuple[str, str, int, bytes]] = []
    complete = False
    with open(file, "rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                elif isinstance(record, Message) and record.channel_id in channels:
                    topic, msgtype = channels[record.channel_id]
                    out.append((topic, msgtype, int(record.log_time), bytes(record.data)))
                elif isinstance(record, Footer):
                    complete = True
        except Exception:  # EndOfFile, a cut record or chunk: the rest is lost
            complete = False
    return out, complete


def _raw_messages(path: Path, topics=None) -> tuple[list, dict, int]:
    """([(topic, msgtype, time ns, bytes)] in bag time order, custom metadata, recovered
    count (0 = the bag was whole)). Only the topics for which `topics(name)` is true
    when given."""
    try:
        reader = _open_reader(path)
        try:
            custom = dict(getattr(getattr(reader.storage, "metadata", None), "custom", None)
                          or {})
            wanted = [c for c in reader.connections if topics is None or topics(c.topic)]
            # rosbags reads *every* connection when given none: skip instead
            out = [(c.topic, c.msgtype, int(t), bytes(d))
                   for c, t, d in (_iter_messages(path, reader, wanted) if wanted else ())]
        finally:
            reader.close()
        return out, custom, 0
    except DataFileError as exc:
        if _mcap_file(path) is None or not (path.exists()):
            raise
        try:
            recovered, _complete = recover_mcap(path)
        except (DataFileError, OSError):
            raise exc from None
        if not recovered:
            raise DataFileError(path, f"truncated bag with no complete message ({exc})") \
                from exc
        warnings.warn(f"{path}: truncated: {len(recovered)} recovered", TruncatedBagWarning,
                      stacklevel=3)
        out = [m for m in recovered if topics is None or topics(m[0])]
        out.sort(key=lambda m: m[2])
        return out, {}, len(recovered)


def _open_reader(path: Path) -> Reader:
    if not path.exists():
        raise DataFileError(path, "no such bag")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags ReaderError, yaml/OS errors on a corrupt bag
        raise DataFileError(path, f"cannot open bag: {exc}") from exc
    return reader


def _iter_messages(path: Path, reader: Reader, connections=()):
    try:
        yield from reader.messages(connections=connections)
    except GliderAdcpNavError:
        raise
    except Exception as exc:  # truncated chunk, bad compression, broken index
        raise DataFileError(path, f"corrupt or truncated bag: {exc}") from exc


def bag_topic_types(path) -> dict[str, str]:
    """{topic: message type} of a bag: from its index (no messages read), or for a
    recording cut short (no footer, no metadata) from the messages it recovers."""
    path = Path(path)
    try:
        reader = _open_reader(path)
    except DataFileError:
        return {topic: msgtype for topic, msgtype, _t, _d in _raw_messages(path)[0]}
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


def iter_bag_raw(path) -> Iterator[tuple[str, str, int, bytes]]:
    """Every message of a bag as (topic, msgtype, bag time ns, CDR bytes), in bag time
    order, for raw replay (a truncated bag: its recovered messages)."""
    yield from _raw_messages(Path(path))[0]


PRESSURE_OFFSET_KEY = "glider_adcp_nav.pressure_offset_pa"


def bag_pressure_offset_pa(custom: dict) -> float:
    """The surface pressure (Pa) to subtract from a bag's FluidPressure (module doc)."""
    if PRESSURE_OFFSET_KEY in custom:
        return float(custom[PRESSURE_OFFSET_KEY])
    if "glider_adcp_nav.pressure_latitude_deg" in custom:
        return 0.0  # written by this package before FluidPressure became absolute
    return STANDARD_ATMOSPHERE_PA


def read_dive_bag(path, *, namespace: str | None = None,
                  pressure_offset_pa: float | None = None,
                  vectorised: bool = True) -> tuple[DiveRecord, Counter]:
    """Read the input topics of a bag into a DiveRecord.

    `namespace`: the topics' namespace ("" the root, "sg171"); None (default): the one
    the bag's input topics are under (a vehicle's recording, `namespace:=sg171`), the
    root when it has them; a bag with the inputs of several namespaces is refused.

    `pressure_offset_pa`: surface pressure subtracted from the FluidPressure (None: from
    the bag, see the module docstring). Returns (record, rejected) where `rejected` counts
    messages that were dropped or
    reordered, by ``"<stream>/<reason>"``. Messages on other topics are ignored.
    `vectorised` (default): decode through `msg_adapters.bulk`, which gives the same
    result as decoding message by message (False; kept to test exactly that).
    """
    path = Path(path)
    rejected: Counter = Counter()
    messages, custom, recovered = _raw_messages(
        path, lambda topic: _input_namespace(topic) is not None)
    if namespace is None:
        namespace = _bag_namespace(path, {_input_namespace(m[0]) for m in messages})
    topics = {topic_name(name, namespace): name for name in INPUT_STREAMS}
    messages = [m for m in messages if m[0] in topics]
    raw: dict[str, list[bytes]] = {s: [] for s in INPUT_STREAMS.values()}
    if recovered:
        rejected["bag/truncated_recovered"] = recovered
    for topic, msgtype, _time_ns, data in messages:
        name = topics[topic]
        stream = INPUT_STREAMS[name]
        if msgtype != TOPICS[name].msgtype:
            rejected[f"{stream}/wrong_msgtype"] += 1
            continue
        raw[stream].append(data)
    try:
        offset = bag_pressure_offset_pa(custom) if pressure_offset_pa is None \
            else float(pressure_offset_pa)
    except ValueError as exc:
        raise DataFileError(path, f"bad {PRESSURE_OFFSET_KEY}: {exc}") from exc
    # the fixes first: the depths' pressure conversion needs their latitude
    streams = {"gps_fixes": _decode_stream("gps_fixes", raw["gps_fixes"], rejected,
                                           vectorised)}
    latitude = pressure_latitude_deg([f for f in streams["gps_fixes"] if f is not None])
    for stream in ("ensembles", "attitudes", "depths", "ttw"):
        streams[stream] = _decode_stream(stream, raw[stream], rejected, vectorised,
                                         latitude_deg=latitude, pressure_offset_pa=offset)
    streams = {s: [sample for sample in streams[s] if sample is not None]
               for s in INPUT_STREAMS.values()}
    for stream, items in streams.items():
        times = [s.time_s for s in items]
        rejected[f"{stream}/reordered"] += sum(b < a for a, b in zip(times, times[1:]))
    metadata = {k: v for k, v in custom.items() if not k.startswith("glider_adcp_nav.")}
    try:
        record, removed = DiveRecord.from_unsorted(metadata=metadata, **streams)
    except GliderAdcpNavError as exc:
        raise DataFileError(path, f"bag does not hold a dive: {exc}") from exc
    for key, count in removed.items():
        rejected[key.replace("duplicate_", "") + "/duplicate"] += count
    return record, +rejected  # unary + drops zero counts


def _input_namespace(topic: str) -> str | None:
    """The namespace ("" the root) of `topic` when it is one of the input topics."""
    for name in INPUT_STREAMS:
        if topic.endswith("/" + name):  # ("/adcp/ensemble" itself: the root, "")
            return topic[:-len(name) - 1].strip("/")
    return None


def _bag_namespace(path, namespaces: set) -> str:
    """The namespace of a bag's inputs: the root's when present, else the only one."""
    if "" in namespaces or not namespaces:
        return ""
    if len(namespaces) > 1:
        raise DataFileError(path, "holds the inputs of several namespaces ("
                                  f"{', '.join('/' + n for n in sorted(namespaces))}): "
                                  "one glider's recording per bag")
    return next(iter(namespaces))


def _decode_stream(stream: str, datas: list[bytes], rejected: Counter, vectorised: bool,
                   **context) -> list:
    """The samples of one stream's CDR messages, in bag order (None where rejected; the
    reasons counted in `rejected`)."""
    msgtype = TOPICS[_STREAM_TOPICS[stream]].msgtype

    def decode_one(i):
        try:
            msg = adapters.deserialize(datas[i], msgtype)
        except Exception:  # rosbags raises assorted errors on malformed CDR
            rejected[f"{stream}/undecodable"] += 1
            return None
        try:
            if stream == "depths":
                return adapters.depth_from_msg(msg, context["latitude_deg"],
                                               pressure_offset_pa=context["pressure_offset_pa"])
            return _READERS[stream](msg)
        except MessageAdapterError as exc:
            rejected[f"{stream}/{exc.reason}"] += 1
            return None

    if not vectorised:
        return [decode_one(i) for i in range(len(datas))]
    from msg_adapters.bulk import decode_many

    return decode_many(msgtype, datas, decode_one, **context)


_READERS = {
    "ensembles": adapters.ensemble_from_msg,
    "attitudes": adapters.attitude_from_msg,
    "ttw": adapters.ttw_from_msg,
    "gps_fixes": adapters.gps_fix_from_msg,
}


def _qos_of_topic(topic: str):
    """Bag QoS of an absolute topic: that of the longest TOPICS name it ends with
    (so a latched topic replays latched), else the "stream" profile."""
    names = [n for n in TOPICS if topic == topic_name(n) or topic.endswith("/" + n.lstrip("/"))]
    return adapters.bag_qos(max(names, key=len) if names else "stream")


class BagRecorder:
    """Writes already-serialized messages to a new MCAP bag (the recorder node's sink),
    crash-safe (module docstring): every `flush_period_s` (wall clock, checked at each
    write; `flush()` from a timer covers a quiet input) the pending chunk is closed and
    written through to the disk.

    Connections are created on first use of each (topic, msgtype). Use as a context
    manager or call `close()`; writing after close raises DataFileError.
    """

    def __init__(self, path, flush_period_s: float = 2.0):
        self.path = Path(path)
        self.flush_period_s = float(flush_period_s)
        self._writer = _writer(self.path)
        self._connections: dict[tuple[str, str], object] = {}
        self._counts: Counter = Counter()
        self.message_count = 0
        self._last_flush = time.monotonic()
        self._write_provisional_metadata()

    def _write_provisional_metadata(self) -> None:
        """metadata.yaml as it would be now (replaced by rosbags' own on close)."""
        storage = self._writer.storage
        topics = [{"topic_metadata": {"name": t, "type": m, "serialization_format": "cdr",
                                      "offered_qos_profiles": [], "type_description_hash": ""},
                   "message_count": self._counts[(t, m)]} for t, m in self._connections]
        info = {"version": 9, "storage_identifier": "mcap",
                "relative_file_paths": [storage.path.name],
                "duration": {"nanoseconds": 0}, "starting_time": {"nanoseconds_since_epoch": 0},
                "message_count": self.message_count, "topics_with_message_count": topics,
                "compression_format": "", "compression_mode": "", "files": [],
                "custom_data": {"glider_adcp_nav.provisional": "true"}, "ros_distro": "rosbags"}
        from ruamel.yaml import YAML  # rosbags' own YAML library

        tmp = self.path / "metadata.yaml.tmp"
        with open(tmp, "w", encoding="utf8") as f:
            YAML(typ="safe").dump({"rosbag2_bagfile_information": info}, f)
        os.replace(tmp, self.path / "metadata.yaml")

    def flush(self) -> None:
        """Close the pending MCAP chunk and write it through to the disk."""
        if self._writer is None:
            return
        storage = self._writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())
        self._write_provisional_metadata()
        self._last_flush = time.monotonic()

    def write_raw(self, topic: str, msgtype: str, time_ns: int, data: bytes) -> None:
        if self._writer is None:
            raise DataFileError(self.path, "recorder is closed")
        if isinstance(time_ns, bool) or not isinstance(time_ns, int) or time_ns <= 0:
            raise DataFileError(self.path, f"bag time {time_ns!r} ns must be a positive int")
        key = (topic, msgtype)
        conn = self._connections.get(key)
        if conn is None:
            if msgtype not in adapters.TYPESTORE.types:
                raise DataFileError(self.path, f"unknown message type {msgtype!r} "
                                               f"for topic {topic!r}")
            conn = self._writer.add_connection(topic, msgtype, typestore=adapters.TYPESTORE,
                                               offered_qos_profiles=[_qos_of_topic(topic)])
            self._connections[key] = conn
            self._write_provisional_metadata()
        self._writer.write(conn, time_ns, bytes(data))
        self.message_count += 1
        self._counts[key] += 1
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
