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
``reordered``). A missing, corrupt or truncated bag raises `DataFileError` naming the path.
"""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path
from typing import Iterator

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


def iter_bag_raw(path) -> Iterator[tuple[str, str, int, bytes]]:
    """Every message of a bag as (topic, msgtype, bag time ns, CDR bytes), in bag time
    order, for raw replay."""
    path = Path(path)
    reader = _open_reader(path)
    try:
        for conn, time_ns, data in _iter_messages(path, reader):
            yield conn.topic, conn.msgtype, int(time_ns), bytes(data)
    finally:
        reader.close()


PRESSURE_OFFSET_KEY = "glider_adcp_nav.pressure_offset_pa"


def bag_pressure_offset_pa(custom: dict) -> float:
    """The surface pressure (Pa) to subtract from a bag's FluidPressure (module doc)."""
    if PRESSURE_OFFSET_KEY in custom:
        return float(custom[PRESSURE_OFFSET_KEY])
    if "glider_adcp_nav.pressure_latitude_deg" in custom:
        return 0.0  # written by this package before FluidPressure became absolute
    return STANDARD_ATMOSPHERE_PA


def read_dive_bag(path, *, namespace: str = "",
                  pressure_offset_pa: float | None = None) -> tuple[DiveRecord, Counter]:
    """Read the input topics of a bag into a DiveRecord.

    `pressure_offset_pa`: surface pressure subtracted from the FluidPressure (None: from
    the bag, see the module docstring). Returns (record, rejected) where `rejected` counts messages that were dropped or
    reordered, by ``"<stream>/<reason>"``. Messages on other topics are ignored.
    """
    path = Path(path)
    reader = _open_reader(path)
    rejected: Counter = Counter()
    topics = {topic_name(name, namespace): name for name in INPUT_STREAMS}
    streams: dict[str, list] = {s: [] for s in INPUT_STREAMS.values()}
    pressures = []  # (msg) converted once the latitude is known
    last_time = {}
    try:
        custom = dict(getattr(getattr(reader.storage, "metadata", None), "custom", None) or {})
        wanted = [c for c in reader.connections if c.topic in topics]
        # rosbags reads *every* connection when given none: skip instead
        messages = _iter_messages(path, reader, wanted) if wanted else ()
        for conn, _time_ns, data in messages:
            name = topics[conn.topic]
            stream = INPUT_STREAMS[name]
            if conn.msgtype != TOPICS[name].msgtype:
                rejected[f"{stream}/wrong_msgtype"] += 1
                continue
            try:
                msg = adapters.deserialize(bytes(data), conn.msgtype)
            except Exception:  # rosbags raises assorted errors on malformed CDR
                rejected[f"{stream}/undecodable"] += 1
                continue
            if stream == "depths":
                pressures.append(msg)
                continue
            try:
                sample = _READERS[stream](msg)
            except MessageAdapterError as exc:
                rejected[f"{stream}/{exc.reason}"] += 1
                continue
            streams[stream].append(sample)
    finally:
        reader.close()
    latitude = pressure_latitude_deg(streams["gps_fixes"])
    try:
        offset = bag_pressure_offset_pa(custom) if pressure_offset_pa is None \
            else float(pressure_offset_pa)
    except ValueError as exc:
        raise DataFileError(path, f"bad {PRESSURE_OFFSET_KEY}: {exc}") from exc
    for msg in pressures:
        try:
            streams["depths"].append(adapters.depth_from_msg(msg, latitude,
                                                             pressure_offset_pa=offset))
        except MessageAdapterError as exc:
            rejected[f"depths/{exc.reason}"] += 1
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
    """Writes already-serialized messages to a new MCAP bag (the recorder node's sink).

    Connections are created on first use of each (topic, msgtype). Use as a context
    manager or call `close()`; writing after close raises DataFileError.
    """

    def __init__(self, path):
        self.path = Path(path)
        self._writer = _writer(self.path)
        self._connections: dict[tuple[str, str], object] = {}
        self.message_count = 0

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
        self._writer.write(conn, time_ns, bytes(data))
        self.message_count += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
