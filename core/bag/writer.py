"""Write a recording in the rosbag2 layout: a directory with MCAP files and metadata.yaml.

Messages are stored as the serialized bytes they were received as. Each MCAP
file is opened with ``'xb'`` (a recording is never overwritten) and every
completed chunk is handed to the operating system as soon as it is written:
after a crash, everything up to the last completed chunk can be recovered
(:mod:`kinestream.core.bag.recover`).
"""

from __future__ import annotations

from importlib.metadata import version
from typing import IO, TYPE_CHECKING, Self, cast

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


class BagWriter:
    """Writer of one recording.

    Args:
        path: the bag directory; must not exist.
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
        try:
            path.mkdir(parents=True, exist_ok=False)
        except FileExistsError as err:
            msg = f'{path}: exists already; a recording is never overwritten'
            raise BagError(msg) from err
        self.path = path
        self._compression = COMPRESSION[compression]
        self._chunk_size = chunk_size
        self._max_size = max_file_size
        self._max_duration = max_file_duration
        self._topics: dict[str, TopicInfo] = {}
        self._files: list[FileStats] = []
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._stream: _FlushedFile | None = None
        self._writer: Writer | None = None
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
        if self._writer is not None:
            self._register(self._writer, topic)

    def write(
        self, topic: str, data: bytes, *, log_time: int, publish_time: int | None = None
    ) -> None:
        """Write one serialized message (CDR bytes) with its log time, ns."""
        if topic not in self._topics:
            msg = f'{topic}: topic was not added to {self.path}'
            raise BagError(msg)
        writer = self._writer_for(log_time)
        stats = self._files[-1]
        writer.add_message(
            self._channels[topic],
            log_time=log_time,
            data=data,
            publish_time=log_time if publish_time is None else publish_time,
            sequence=stats.topic_counts.get(topic, 0),
        )
        stats.add(topic, log_time)

    def flush(self) -> None:
        """Complete the chunk in progress and hand it to the operating system."""
        if self._writer is not None:
            self._writer.flush()  # type: ignore[no-untyped-call]

    def close(self) -> Path:
        """Finish the last file and write metadata.yaml; returns the bag directory."""
        if self._closed:
            return self.path
        self._finish_file()
        self._closed = True
        write_metadata(self.path, metadata(self.topics, self._files))
        return self.path

    def _writer_for(self, log_time: int) -> Writer:
        if self._closed:
            msg = f'{self.path}: closed'
            raise BagError(msg)
        if self._writer is not None and self._stream is not None:
            stats = self._files[-1]
            full = self._max_size and self._stream.tell() >= self._max_size
            long = (
                self._max_duration and stats.count and log_time - stats.start >= self._max_duration
            )
            if full or long:
                self._finish_file()
        if self._writer is None:
            self._start_file()
        assert self._writer is not None
        return self._writer

    def _start_file(self) -> None:
        name = f'{self.path.name}_{len(self._files)}.mcap'
        self._stream = _FlushedFile(self.path / name)
        self._writer = Writer(
            cast('IO[bytes]', self._stream),
            chunk_size=self._chunk_size,
            compression=self._compression,
        )
        self._writer.start(profile='ros2', library=LIBRARY)
        self._files.append(FileStats(path=name))
        self._schemas.clear()
        self._channels.clear()
        for topic in self._topics.values():
            self._register(self._writer, topic)

    def _register(self, writer: Writer, topic: TopicInfo) -> None:
        if topic.type not in self._schemas:
            self._schemas[topic.type] = writer.register_schema(
                name=topic.type,
                encoding='ros2msg',
                data=message_definition(topic.type).encode(),
            )
        self._channels[topic.name] = writer.register_channel(
            topic=topic.name,
            message_encoding=topic.serialization_format,
            schema_id=self._schemas[topic.type],
            metadata={'offered_qos_profiles': topic.qos_yaml(), 'topic_type_hash': topic.type_hash},
        )

    def _finish_file(self) -> None:
        if self._writer is not None and self._stream is not None:
            self._writer.finish()  # type: ignore[no-untyped-call]
            self._stream.close()
        self._writer = None
        self._stream = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
