"""Read MCAP bags (one file or a rosbag2 split folder) with topic and time filters.

Damage is survived, reported and never guessed at: a truncated file (writer killed) is read
up to its last complete record; in a file with a summary each chunk is read on its own,
CRC-checked, and a damaged chunk is skipped (its time span reported) while the rest is
read. A file with nothing readable, or not MCAP at all, raises BagReadError naming the file
and the byte offset.
"""

from collections.abc import Iterator
from dataclasses import dataclass, field
import importlib
from pathlib import Path
import re
import struct

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk, StreamReader
import zstandard

from flipper_control.bag.errors import BagError, BagReadError
from flipper_control.bag.qos import parse_offered_qos, QosDict

MAGIC = b'\x89MCAP0\r\n'
CHUNK_RECORD_PREFIX = 1 + 8   # opcode, record length: ChunkIndex.chunk_start_offset points here
# What mcap and its decompressors raise on damaged bytes (zstd and lz4 raise their own).
DAMAGE = (McapError, ValueError, OSError, EOFError, KeyError, IndexError, struct.error,
          zstandard.ZstdError, RuntimeError, OverflowError, MemoryError)
# A record or chunk claiming more is damage, not data: never allocate what a flipped length
# asks for (rosbag2 chunks are 768 KiB by default; ours 64 KiB).
MAX_RECORD_BYTES = 1 << 30
_INDEX = re.compile(r'_(\d+)\.mcap$')


@dataclass
class BagMessage:
    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class Recovery:
    """Damage survived: where, why, and what was lost (the rest of a file, or one chunk)."""

    path: Path
    messages: int    # read from this file before the damage
    offset: int
    reason: str
    lost: str = 'the rest of the file'

    def describe(self) -> str:
        return (f'{self.path}: damaged at offset {self.offset} ({self.reason}); lost '
                f'{self.lost}; {self.messages} messages read before it')


@dataclass
class ReadReport:
    recovered: list[Recovery] = field(default_factory=list)
    unknown_types: dict[str, int] = field(default_factory=dict)


def bag_files(path: str | Path) -> list[Path]:
    """List a bag's .mcap files: the file itself, or a folder's files in split order."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob('*.mcap'), key=lambda p: (
            int(m.group(1)) if (m := _INDEX.search(p.name)) else -1, p.name))
        if not files:
            raise BagReadError(f'{path}: folder holds no .mcap file')
        return files
    if not path.exists():
        raise BagReadError(f'{path}: no such file or folder')
    return [path]


def _summary(path: Path):
    """Read the file's MCAP summary; None for a file without a usable one (cut, damaged)."""
    with path.open('rb') as handle:
        try:
            return make_reader(handle).get_summary()
        except DAMAGE:
            return None


def _check_magic(path: Path) -> None:
    with path.open('rb') as handle:
        head = handle.read(len(MAGIC))
    if not head:
        raise BagReadError(f'{path}: empty file (0 bytes), not an MCAP bag')
    if head != MAGIC:
        raise BagReadError(f'{path}: not an MCAP file (bad magic at offset 0: {head[:8]!r})')


def _wanted(topic: str, log_time: int, topics, start_ns, end_ns) -> bool:
    return ((topics is None or topic in topics) and (start_ns is None or log_time >= start_ns)
            and (end_ns is None or log_time < end_ns))


class BagReader:
    """Iterate a bag's messages in log-time order per file, files in split order."""

    def __init__(self, path: str | Path) -> None:
        self.files = bag_files(path)
        for file in self.files:
            _check_magic(file)
        self.report = ReadReport()

    def topics(self) -> dict[str, str]:
        """Topic -> type of the whole bag: from the summaries, or a scan if one is missing."""
        found: dict[str, str] = {}
        for path in self.files:
            summary = _summary(path)
            if summary is None:
                found.update({m.topic: m.type_name for m in self._stream_messages(
                    path, None, None, None)})
                continue
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                found[channel.topic] = schema.name if schema else ''
        return found

    def offered_qos(self) -> dict[str, list[QosDict]]:
        """Topic -> the recorded publishers' QoS (channel metadata, v8 or v9 text).

        A topic whose QoS text is missing or unreadable maps to [] (replay's default).
        """
        found: dict[str, list[QosDict]] = {}
        for path in self.files:
            summary = _summary(path)
            for channel in (summary.channels.values() if summary else ()):
                try:
                    profiles = parse_offered_qos(channel.metadata.get('offered_qos_profiles'))
                except BagError:
                    profiles = []
                found[channel.topic] = found.get(channel.topic) or profiles
        return found

    def messages(self, topics: set[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        for path in self.files:
            yield from self._file_messages(path, topics, start_ns, end_ns)

    def _file_messages(self, path: Path, topics, start_ns, end_ns) -> Iterator[BagMessage]:
        summary = _summary(path)
        if summary is None or not summary.chunk_indexes:
            yield from self._stream_messages(path, topics, start_ns, end_ns)
            return
        with path.open('rb') as handle:
            yield from self._chunk_messages(path, handle, summary, topics, start_ns, end_ns)

    def _chunk_messages(self, path: Path, handle, summary, topics, start_ns,
                        end_ns) -> Iterator[BagMessage]:
        """Chunk by chunk in start-time order, each CRC-checked; a damaged one is skipped."""
        count = 0
        for index in sorted(summary.chunk_indexes,
                            key=lambda c: (c.message_start_time, c.chunk_start_offset)):
            if (end_ns is not None and index.message_start_time >= end_ns) or (
                    start_ns is not None and index.message_end_time < start_ns):
                continue
            try:
                handle.seek(index.chunk_start_offset + CHUNK_RECORD_PREFIX)
                records = _chunk_records(Chunk.read(ReadDataStream(handle)))
            except DAMAGE as error:
                self._chunk_lost(path, count, index.chunk_start_offset, error, index)
                continue
            for record in sorted((r for r in records if isinstance(r, Message)),
                                 key=lambda r: r.log_time):
                channel = summary.channels.get(record.channel_id)
                if channel is None or not _wanted(channel.topic, record.log_time, topics,
                                                  start_ns, end_ns):
                    continue
                count += 1
                schema = summary.schemas.get(channel.schema_id)
                yield BagMessage(channel.topic, schema.name if schema else '', record.log_time,
                                 record.publish_time, record.data)

    def _stream_messages(self, path: Path, topics, start_ns, end_ns) -> Iterator[BagMessage]:
        """Read record by record from the start (a file without a summary).

        A damaged chunk is skipped; a cut file is read up to its last complete record.
        """
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        count, handle = 0, path.open('rb')
        try:
            for record in StreamReader(handle, skip_magic=False, emit_chunks=True,
                                       record_size_limit=MAX_RECORD_BYTES).records:
                for inner in self._unchunked(path, record, handle.tell(), count):
                    if isinstance(inner, Schema):
                        schemas[inner.id] = inner
                    elif isinstance(inner, Channel):
                        channels[inner.id] = inner
                    elif isinstance(inner, Message) and inner.channel_id in channels:
                        channel = channels[inner.channel_id]
                        count += 1
                        if _wanted(channel.topic, inner.log_time, topics, start_ns, end_ns):
                            schema = schemas.get(channel.schema_id)
                            yield BagMessage(channel.topic, schema.name if schema else '',
                                             inner.log_time, inner.publish_time, inner.data)
        except DAMAGE as error:
            offset = handle.tell()
            if count == 0 and not self.report.recovered:
                raise BagReadError(f'{path}: corrupt MCAP at offset {offset}: '
                                   f'{_reason(error)}') from error
            self.report.recovered.append(Recovery(path, count, offset, _reason(error)))
        finally:
            handle.close()

    def _unchunked(self, path: Path, record, offset: int, count: int) -> list:
        """Return a chunk's records (CRC-checked), [] for a damaged one; others as they are."""
        if not isinstance(record, Chunk):
            return [record]
        try:
            return _chunk_records(record)
        except DAMAGE as error:
            self._chunk_lost(path, count, offset, error, record)
            return []

    def _chunk_lost(self, path: Path, count: int, offset: int, error: Exception,
                    times) -> None:
        """Report a skipped chunk; times has message_start_time / message_end_time (ns)."""
        span = (times.message_end_time - times.message_start_time) / 1e9
        self.report.recovered.append(Recovery(
            path, count, offset, _reason(error), f'one chunk of {span:.3f} s (log time '
            f'{times.message_start_time} to {times.message_end_time} ns)'))


def _chunk_records(chunk: Chunk) -> list:
    """Decompress and CRC-check a chunk; a size beyond MAX_RECORD_BYTES is damage."""
    if chunk.uncompressed_size > MAX_RECORD_BYTES:
        raise McapError(f'chunk claims {chunk.uncompressed_size} bytes uncompressed')
    return breakup_chunk(chunk, validate_crc=True)


def _reason(error: Exception) -> str:
    return f'{type(error).__name__}: {error}' if str(error) else type(error).__name__


def ros_messages(reader: BagReader, topics: set[str] | None = None,
                 start_ns: int | None = None, end_ns: int | None = None):
    """Yield (BagMessage, deserialized ROS message); unknown types are counted in the report."""
    # Deferred, so the bag core imports without rclpy; only deserialising needs it.
    from rclpy.serialization import deserialize_message  # noqa: TID251

    for message in reader.messages(topics, start_ns, end_ns):
        kind = message_class(message.type_name)
        if kind is None:
            unknown = reader.report.unknown_types
            unknown[message.type_name] = unknown.get(message.type_name, 0) + 1
            continue
        yield message, deserialize_message(message.data, kind)


def message_class(type_name: str):
    """Import the Python class of pkg/msg/Type, or None if it is not installed.

    Also an action's or service's sub-message, e.g. pkg/action/Swim_FeedbackMessage.
    """
    parts = type_name.split('/')
    if len(parts) != 3:
        return None
    try:
        module = importlib.import_module(f'{parts[0]}.{parts[1]}')
        if parts[1] in ('action', 'srv') and '_' in parts[2]:   # Swim_FeedbackMessage
            interface, _, member = parts[2].partition('_')
            owner = getattr(module, interface)
            return getattr(getattr(owner, 'Impl', owner), member, None) or getattr(owner, member)
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        return None
