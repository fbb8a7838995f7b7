"""Write a recording in the rosbag2 layout: a directory with MCAP files and metadata.yaml.

Messages are stored as the serialized bytes they were received as. Nothing is
created before the first message: a recording that gets none leaves nothing
behind. Each MCAP file is opened with ``'xb'`` (a recording is never
overwritten) and every completed chunk is handed to the operating system as
soon as it is written: after a crash, everything up to the last completed
chunk can be recovered (:mod:`kinestream.core.bag.recover`).

As rosbag2_storage_mcap does, each file holds a Metadata record named
``rosbag2`` whose ``serialized_metadata`` is the YAML of the recording's
metadata (metadata.yaml's ``rosbag2_bagfile_information``): one written when
the file is opened, the recording so far, and one when it is finished; the
last file's last one is the recording's metadata.yaml.

Split files never go back in log time: messages may come out of log-time
order (from topics that lag each other), so a file that is full stays open
for those older than the first log time its successor takes (one past its
latest), until every topic of the bag has reached that time (a topic whose
latest message is in a finished file has stopped: it is not waited for);
the successor is opened by the first message it takes. At most
:data:`MAX_OPEN_FILES` files are open: a topic may lag the others by that
many files less one (the oldest is finished when one more is due). A
message older still, its own file finished (a topic whose times went back,
as a looping replay's, or lagged beyond that), is logged at the earliest
time still open, its own time kept as its publish time.
"""

from __future__ import annotations

from importlib.metadata import version
from typing import IO, TYPE_CHECKING, Any, Self, cast

import yaml
from mcap.writer import CompressionType, Writer

from kinestream.core.bag.metadata import metadata, write_metadata
from kinestream.core.bag.msgdefs import message_definition
from kinestream.core.bag.topics import FileStats, TopicInfo
from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from pathlib import Path

COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}
LIBRARY = f'kinestream {version("kinestream")}, mcap {version("mcap")}'
#: The MCAP Metadata record that rosbag2_storage_mcap writes, and its key.
ROSBAG2_METADATA = 'rosbag2'
SERIALIZED_METADATA = 'serialized_metadata'
#: Files open at once: full ones kept for the messages of topics that lag.
MAX_OPEN_FILES = 8


class _FlushedFile:
    """A binary file that hands every write to the operating system at once.

    The MCAP writer writes a completed chunk in one call, so a chunk is on
    disk (in the OS cache) as soon as it is completed, and survives a kill.
    """

    def __init__(self, path: Path) -> None:
        self._file = path.open('xb')

    def write(self, data: bytes) -> int:
        written = self._file.write(data)
        self._file.flush()
        return written

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class _OpenFile:
    """One MCAP file being written: its writer, statistics, schema and channel ids."""

    def __init__(
        self, path: Path, name: str, *, index: int, chunk_size: int, compression: CompressionType
    ) -> None:
        self.index = index  # its place among the recording's files
        self.stream = _FlushedFile(path / name)
        self.writer = Writer(
            cast('IO[bytes]', self.stream), chunk_size=chunk_size, compression=compression
        )
        self.writer.start(profile='ros2', library=LIBRARY)
        self.stats = FileStats(path=name)
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        #: once its successor is open: the first log time the successor takes
        self.before: int | None = None
        #: topics that have reached ``before`` since
        self.passed: set[str] = set()

    def register(self, topic: TopicInfo) -> None:
        if topic.type not in self.schemas:
            self.schemas[topic.type] = self.writer.register_schema(
                name=topic.type,
                encoding='ros2msg',
                data=message_definition(topic.type).encode(),
            )
        self.channels[topic.name] = self.writer.register_channel(
            topic=topic.name,
            message_encoding=topic.serialization_format,
            schema_id=self.schemas[topic.type],
            metadata={'offered_qos_profiles': topic.qos_yaml(), 'topic_type_hash': topic.type_hash},
        )

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int) -> None:
        self.writer.add_message(
            self.channels[topic],
            log_time=log_time,
            data=data,
            publish_time=publish_time,
            sequence=self.stats.topic_counts.get(topic, 0),
        )
        self.stats.add(topic, log_time)

    def add_metadata(self, data: dict[str, Any]) -> None:
        """The rosbag2 Metadata record: the recording's metadata so far."""
        info = yaml.safe_dump(data['rosbag2_bagfile_information'], sort_keys=False)
        self.writer.add_metadata(ROSBAG2_METADATA, {SERIALIZED_METADATA: info})

    def finish(self, data: dict[str, Any]) -> None:
        self.add_metadata(data)
        self.writer.finish()  # type: ignore[no-untyped-call]
        self.stream.close()


class BagWriter:
    """Writer of one recording.

    Args:
        path: the bag directory; must not exist. It is created with the first message.
        compression: chunk compression, ``zstd``, ``lz4`` or ``none``.
        chunk_size: uncompressed bytes after which a chunk is completed.
        max_file_size: start a new MCAP file once one reaches this many bytes (0: never).
        max_file_duration: start a new MCAP file once one spans this many
            nanoseconds of log time (0: never).

    """

    def __init__(
        self,
        path: Path,
        *,
        compression: str = 'zstd',
        chunk_size: int = 1 << 20,
        max_file_size: int = 0,
        max_file_duration: int = 0,
    ) -> None:
        if compression not in COMPRESSION:
            msg = f'compression {compression!r}: expected one of {", ".join(COMPRESSION)}'
            raise BagError(msg)
        if path.exists():
            msg = f'{path}: exists already; a recording is never overwritten'
            raise BagError(msg)
        self.path = path
        self._compression = COMPRESSION[compression]
        self._chunk_size = chunk_size
        self._max_size = max_file_size
        self._max_duration = max_file_duration
        self._topics: dict[str, TopicInfo] = {}
        self._files: list[FileStats] = []
        self._open: list[_OpenFile] = []  # oldest first, the current file last
        self._floor = 0  # log times below this go to a finished file
        self._latest_file: dict[str, int] = {}  # the file of each topic's latest message
        self._closed = False

    @property
    def topics(self) -> tuple[TopicInfo, ...]:
        """The topics added so far."""
        return tuple(self._topics.values())

    @property
    def files(self) -> tuple[FileStats, ...]:
        """Statistics of the files written so far."""
        return tuple(self._files)

    def add_topic(self, topic: TopicInfo) -> None:
        """Add a topic; its messages can be written from then on."""
        if topic.name in self._topics:
            msg = f'{topic.name}: topic added twice to {self.path}'
            raise BagError(msg)
        message_definition(topic.type)
        self._topics[topic.name] = topic
        for file in self._open:
            file.register(topic)

    def write(
        self, topic: str, data: bytes, *, log_time: int, publish_time: int | None = None
    ) -> None:
        """Write one serialized message (CDR bytes) with its log time, ns."""
        if topic not in self._topics:
            msg = f'{topic}: topic was not added to {self.path}'
            raise BagError(msg)
        if self._closed:
            msg = f'{self.path}: closed'
            raise BagError(msg)
        publish_time = log_time if publish_time is None else publish_time
        file = self._file_for(log_time)
        file.write(topic, data, max(log_time, self._floor), publish_time)
        self._latest_file[topic] = max(self._latest_file.get(topic, 0), file.index)
        self._passed(file, topic)

    def flush(self) -> None:
        """Complete the chunks in progress and hand them to the operating system."""
        for file in self._open:
            file.writer.flush()  # type: ignore[no-untyped-call]

    def close(self) -> Path | None:
        """Finish the files, write metadata.yaml; the bag directory, None if it got no message."""
        if self._closed:
            return self.path if self._files else None
        self._closed = True
        if not self._files:
            return None
        data = metadata(self.topics, self._files)
        for file in self._open:
            file.finish(data)
        self._open.clear()
        write_metadata(self.path, data)
        return self.path

    def _file_for(self, log_time: int) -> _OpenFile:
        """The open file whose log times take ``log_time``; starts the next one when due."""
        if not self._open:
            self._start_file()
        last = self._open[-1]
        if last.before is not None and log_time >= last.before:
            self._start_file()
            return self._open[-1]
        for file in self._open:  # oldest first
            if file.before is not None and log_time < file.before:
                return file
        stats = last.stats
        full = self._max_size and last.stream.tell() >= self._max_size
        long = self._max_duration and log_time - stats.start >= self._max_duration
        if stats.count and (full or long):
            # the successor takes what is past every message of this file
            last.before = stats.end + 1
            if long:
                last.before = max(last.before, stats.start + self._max_duration)
            if log_time >= last.before:
                self._start_file()
                return self._open[-1]
        return last

    def _passed(self, file: _OpenFile, topic: str) -> None:
        """``file`` took ``topic`` past the end of every file before it: finish those all have."""
        for previous in self._open[: self._open.index(file)]:
            previous.passed.add(topic)
        while len(self._open) > 1 and self._open[0].passed >= self._awaited(self._open[0]):
            self._finish(self._open[0])

    def _awaited(self, file: _OpenFile) -> set[str]:
        """The topics ``file`` waits for before it is finished.

        Every topic of the bag, not only those it holds: one that lags may not
        have reached it yet, nor sent its first message; but not one whose
        latest message is in a file finished already (it stopped).
        """
        return {t for t in self._topics if self._latest_file.get(t, file.index) >= file.index}

    def _finish(self, file: _OpenFile) -> None:
        assert file.before is not None  # only a file with a successor is finished early
        file.finish(metadata(self.topics, self._files))
        self._open.remove(file)
        self._floor = file.before

    def _start_file(self) -> None:
        while len(self._open) >= MAX_OPEN_FILES:  # the oldest is finished first
            self._finish(self._open[0])
        if not self._files:
            try:
                self.path.mkdir(parents=True, exist_ok=False)
            except FileExistsError as err:
                msg = f'{self.path}: exists already; a recording is never overwritten'
                raise BagError(msg) from err
        name = f'{self.path.name}_{len(self._files)}.mcap'
        file = _OpenFile(
            self.path,
            name,
            index=len(self._files),
            chunk_size=self._chunk_size,
            compression=self._compression,
        )
        for topic in self._topics.values():
            file.register(topic)
        self._files.append(file.stats)
        self._open.append(file)
        file.add_metadata(metadata(self.topics, self._files))

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
