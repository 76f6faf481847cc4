"""MCAP files as rosbag2 Jazzy's MCAP storage writes them, with time flushing and splits.

As rosbag2_storage_mcap (mcap_storage.cpp) does: profile 'ros2', one schema per type
(name pkg/msg/Type, encoding 'ros2msg', the full definition text), one channel per topic
(message encoding 'cdr', metadata 'offered_qos_profiles' as a YAML string and
'topic_type_hash' RIHS01), log and publish times in ns, and at each file's end a metadata
record named 'rosbag2' whose 'serialized_metadata' is the bag information. A bag is a
folder: <name>_0.mcap, <name>_1.mcap ... and metadata.yaml version 9 written on close, so
`ros2 bag info <folder>` and `ros2 bag play <folder>` work on a full install.

The layer is our own on top of the mcap library (Foxglove's) rather than rosbags' writer:
rosbags writes one file per bag without time-based chunk flushing, and a bag cut by a
crash must lose at most the last flush interval (docs/bags.md).
"""

from dataclasses import dataclass, field
import errno
import os
from pathlib import Path
import shutil
import time

from mcap.writer import CompressionType, Writer
import yaml

from flipper_control.bag.definitions import full_definition, is_generated_type, type_hash
from flipper_control.bag.errors import BagError
from flipper_control.bag.qos import dump_channel_qos, QosDict
from flipper_control.bag.reader import BagReader

COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
               'none': CompressionType.NONE}
LIBRARY = 'flipper_control bag writer'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'


@dataclass
class TopicInfo:
    name: str
    type_name: str
    offered_qos_profiles: list[QosDict] = field(default_factory=list)
    type_description_hash: str = ''
    count: int = 0


class _PositionedFile:
    """A file opened for writing that counts its own position.

    BufferedWriter.tell() asks the kernel (an lseek) at every call, and the writer asks
    after every message whether a chunk went out: two syscalls a message in a recorder.
    """

    def __init__(self, path: Path) -> None:
        self._file = path.open('wb')
        self.position = 0

    def write(self, data) -> int:
        written = self._file.write(data)
        self.position += written
        return written

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


@dataclass
class _File:
    path: Path
    writer: Writer
    handle: _PositionedFile
    channels: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, int] = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int = 0
    count: int = 0
    topic_counts: dict[str, int] = field(default_factory=dict)
    safe_bytes: int = 0     # the file's length up to its last finished chunk
    closed: bool = False


class BagWriter:
    """Write serialized messages to a rosbag2-layout MCAP bag folder.

    A full disk never costs the bag: under min_free_bytes of free space (checked at each
    flush) the file is finished while there is room, and on a write error it is cut back
    to its last finished chunk; either way `stopped` says why, later messages are
    counted in `dropped`, and resume() starts a new file once there is room again.
    """

    def __init__(self, folder: str | Path, compression: str = 'zstd',
                 chunk_size: int = 64 * 1024, flush_interval_s: float = 1.0,
                 split_size_bytes: int = 0, split_duration_s: float = 0.0,
                 min_free_bytes: int = 0) -> None:
        if compression not in COMPRESSION:
            raise BagError(f'compression must be one of {sorted(COMPRESSION)}, got '
                           f'{compression!r}')
        self.folder = Path(folder)
        if self.folder.exists() and any(self.folder.iterdir()):
            raise BagError(f'{self.folder} exists and is not empty: will not overwrite a bag')
        self.folder.mkdir(parents=True, exist_ok=True)
        self.compression = COMPRESSION[compression]
        self.chunk_size = chunk_size
        self.flush_interval_s = flush_interval_s
        self.split_size_bytes = split_size_bytes
        self.split_duration_ns = int(split_duration_s * 1e9)
        self.min_free_bytes = min_free_bytes
        self.topics: dict[str, TopicInfo] = {}
        self.files: list[_File] = []
        self.stopped = ''     # why writing stopped; '' while it records
        self.dropped = 0      # messages not written since
        self._out_of_space = False
        self._last_flush = time.monotonic()
        self._open_file()

    def _open_file(self) -> None:
        path = self.folder / f'{self.folder.name}_{len(self.files)}.mcap'
        handle = _PositionedFile(path)
        writer = Writer(handle, chunk_size=self.chunk_size, compression=self.compression)
        writer.start(profile='ros2', library=LIBRARY)
        handle.flush()
        self.files.append(_File(path, writer, handle, safe_bytes=handle.tell()))
        for topic in self.topics.values():
            self._register(topic)

    def _register(self, topic: TopicInfo) -> None:
        current = self.files[-1]
        if topic.type_name not in current.schemas:
            # An action's or service's sub-message has no .msg: rosbag2 Jazzy stores an
            # empty definition then (MessageDefinition::empty_message_definition_for).
            generated = is_generated_type(topic.type_name)
            current.schemas[topic.type_name] = current.writer.register_schema(
                name=topic.type_name, encoding='' if generated else 'ros2msg',
                data=b'' if generated else full_definition(topic.type_name).encode())
        current.channels[topic.name] = current.writer.register_channel(
            topic=topic.name, message_encoding='cdr',
            schema_id=current.schemas[topic.type_name],
            metadata={'offered_qos_profiles': dump_channel_qos(topic.offered_qos_profiles),
                      'topic_type_hash': topic.type_description_hash})

    def add_topic(self, name: str, type_name: str,
                  offered_qos_profiles: list[QosDict] | None = None) -> None:
        """Declare a topic before writing to it (definition and type hash looked up now).

        offered_qos_profiles: one v9 profile per publisher (bag/qos.py qos_entry).
        """
        if name in self.topics:
            return
        if not is_generated_type(type_name):
            full_definition(type_name)   # raises DefinitionError before anything is written
        topic = TopicInfo(name, _canonical(type_name), list(offered_qos_profiles or []),
                          type_hash(type_name))
        self.topics[name] = topic
        if not self.stopped:
            self._guarded(lambda: self._register(topic))

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> bool:
        """Append one serialized message; flushes by time and splits by size or duration.

        Return False for a message not written (writing stopped: see `stopped`).
        """
        if topic not in self.topics:
            raise BagError(f'topic {topic} was not added to the bag')
        if not isinstance(log_time_ns, int) or log_time_ns < 0:
            raise BagError(f'log_time_ns must be an int >= 0 (ns), got {log_time_ns!r}')
        if self.stopped or not self._guarded(lambda: self._add(topic, data, log_time_ns,
                                                               publish_time_ns)):
            self.dropped += 1
            return False
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()
        return True

    def _add(self, topic: str, data: bytes, log_time_ns: int,
             publish_time_ns: int | None) -> None:
        self._maybe_split(log_time_ns)
        current = self.files[-1]
        before = current.handle.tell()
        current.writer.add_message(channel_id=current.channels[topic], log_time=log_time_ns,
                                   data=data, publish_time=publish_time_ns or log_time_ns)
        if current.handle.tell() != before:   # a chunk was finished: once on disk, it is safe
            current.handle.flush()
            current.safe_bytes = current.handle.tell()
        current.first_ns = log_time_ns if current.first_ns is None else current.first_ns
        current.last_ns = max(current.last_ns, log_time_ns)
        current.count += 1
        current.topic_counts[topic] = current.topic_counts.get(topic, 0) + 1
        self.topics[topic].count += 1

    def flush(self) -> None:
        """Finish the chunk in progress so a crash loses nothing written before this.

        Then check the free space: under min_free_bytes the file is finished now, while
        its summary still fits.
        """
        if self.stopped:
            return
        current = self.files[-1]
        if not self._guarded(lambda: (current.writer.flush(), current.handle.flush())):
            return
        current.safe_bytes = current.handle.tell()
        self._last_flush = time.monotonic()
        free = shutil.disk_usage(self.folder).free
        if free < self.min_free_bytes:
            self._out_of_space = True
            self.stopped = (f'{free / 1e6:.1f} MB free on the disk of {self.folder}, under '
                            f'the {self.min_free_bytes / 1e6:g} MB kept free')
            self._guarded(lambda: self._close_file(current))

    def resume(self) -> bool:
        """Start a new file after a stop for space, once twice min_free_bytes are free."""
        if not (self.stopped and self._out_of_space) or \
                shutil.disk_usage(self.folder).free < 2 * self.min_free_bytes:
            return False
        self.stopped, self._out_of_space = '', False
        return self._guarded(self._open_file)

    def _guarded(self, write) -> bool:
        """Run a write; on an OS error stop, cutting the file back to its last chunk."""
        try:
            write()
            return True
        except OSError as error:
            self._write_failed(error)
            return False

    def _write_failed(self, error: OSError) -> None:
        current = self.files[-1]
        self._out_of_space = self._out_of_space or error.errno in (errno.ENOSPC, errno.EDQUOT)
        self.stopped = self.stopped or (f'write error on {current.path}: '
                                        f'{error.strerror or error}')
        if current.closed:
            return
        current.closed = True
        try:
            current.handle.close()   # its buffer cannot be written: dropped with the error
        except OSError:
            pass
        try:   # what follows the last finished chunk is a torn record
            os.truncate(current.path, current.safe_bytes)
        except OSError:
            pass
        self._recount(current)

    def _recount(self, current: _File) -> None:
        """Count what the cut file still holds, for metadata.yaml."""
        held: dict[str, int] = {}
        times = []
        try:
            for message in BagReader(current.path).messages():
                held[message.topic] = held.get(message.topic, 0) + 1
                times.append(message.log_time_ns)
        except BagError:
            pass
        for topic, count in current.topic_counts.items():
            self.topics[topic].count -= count - held.get(topic, 0)
        current.topic_counts, current.count = held, len(times)
        current.first_ns = min(times) if times else None
        current.last_ns = max(times, default=0)

    def _maybe_split(self, log_time_ns: int) -> None:
        current = self.files[-1]
        if current.count == 0:
            return
        too_big = self.split_size_bytes and current.handle.tell() >= self.split_size_bytes
        too_long = self.split_duration_ns and (
            log_time_ns - current.first_ns >= self.split_duration_ns)
        if too_big or too_long:
            self._close_file(current)
            self._open_file()

    def _close_file(self, current: _File) -> None:
        """Finish a file with the rosbag2 metadata record, as rosbag2's update_metadata does."""
        serialized = yaml.safe_dump(self._metadata()['rosbag2_bagfile_information'],
                                    sort_keys=False)
        current.writer.add_metadata('rosbag2', {'serialized_metadata': serialized})
        current.writer.finish()
        current.handle.close()
        current.closed = True

    def close(self) -> Path:
        """Finish the last file (summary, index) and write metadata.yaml; return the folder.

        BagError if metadata.yaml cannot be written (`flipper_bag reindex` rebuilds it).
        """
        current = self.files[-1]
        if not current.closed:
            self._guarded(lambda: self._close_file(current))
        try:
            (self.folder / 'metadata.yaml').write_text(yaml.safe_dump(self._metadata(),
                                                                      sort_keys=False))
        except OSError as error:
            raise BagError(f'{self.folder}/metadata.yaml not written ({error.strerror}): '
                           f'`flipper_bag reindex {self.folder}` rebuilds it') from error
        return self.folder

    def _metadata(self) -> dict:
        """rosbag2's metadata.yaml (version 9, every field rosbag2_storage's yaml.hpp reads)."""
        starts = [f.first_ns for f in self.files if f.first_ns is not None]
        start = min(starts) if starts else 0
        end = max((f.last_ns for f in self.files), default=0)
        return {'rosbag2_bagfile_information': {
            'version': METADATA_VERSION, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': max(end - start, 0)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(t.count for t in self.topics.values()),
            'topics_with_message_count': [{
                'topic_metadata': {'name': t.name, 'type': t.type_name,
                                   'serialization_format': 'cdr',
                                   'offered_qos_profiles': t.offered_qos_profiles,
                                   'type_description_hash': t.type_description_hash},
                'message_count': t.count} for t in self.topics.values()],
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [f.path.name for f in self.files],
            'files': [{'path': f.path.name,
                       'starting_time': {'nanoseconds_since_epoch': f.first_ns or 0},
                       'duration': {'nanoseconds': max(f.last_ns - (f.first_ns or 0), 0)},
                       'message_count': f.count} for f in self.files],
            'custom_data': None, 'ros_distro': ROS_DISTRO}}


def _canonical(type_name: str) -> str:
    """'pkg/Type' -> 'pkg/msg/Type', the form rosbag2 records."""
    parts = type_name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else type_name
