"""Export a recording's topics: OpenSim .mot/.sto tables, or CSV for any topic.

- ``sensor_msgs/JointState`` to .mot or .sto: one column per joint, the
  positions (rad or m, ``inDegrees=no``) when the messages have them, else
  the efforts, named as OpenSim's inverse dynamics names them
  (``<coordinate>_moment``, ``_force`` for translations ``_tx``, ``_ty``, ``_tz``);
- ``kinestream_msgs/MuscleForces`` to .sto: one column per muscle (N), then
  one per actuator, as OpenSim's static optimisation force files;
- any topic to .csv: ``time`` (the header stamp, else the log time, s) and
  every numeric field, arrays flattened as ``field[i]``; a service-event
  topic that rosbag2 recorded (``package/srv/Name_Event``) gives its
  ``info`` fields, then ``request[0]`` and ``response[0]`` (NaN on the
  events that carry the other one).

Messages are decoded with the bag's own schemas; files are created, never
overwritten.
"""

from __future__ import annotations

import csv
from typing import TYPE_CHECKING, Any

import numpy as np

from kinestream.core.bag.reader import bag_info, read_decoded
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

TRANSLATIONS = ('_tx', '_ty', '_tz')


def write_table(
    path: Path, columns: Sequence[str], times: FloatArray, data: FloatArray, *, name: str
) -> Path:
    """An OpenSim table (version 1 header, tab separated, ``inDegrees=no``), never overwritten.

    Args:
        path: the .mot or .sto file to create.
        columns: (C,) column labels, after ``time``.
        times: (N,) s.
        data: (N, C) values.
        name: the table's name (its first header line).

    """
    rows = np.column_stack([times, data])
    with path.open('x', encoding='utf-8') as stream:
        stream.write(
            f'{name}\nversion=1\nnRows={rows.shape[0]}\nnColumns={rows.shape[1]}\n'
            'inDegrees=no\nendheader\n'
        )
        stream.write('\t'.join(['time', *columns]) + '\n')
        for row in rows:
            time_text = repr(float(row[0]))  # full precision: stamps may be epoch times
            stream.write('\t'.join([time_text, *(f'{v:.10g}' for v in row[1:])]) + '\n')
    return path


def _stamp(message: Any, log_time: int) -> float:  # noqa: ANN401 - a decoded message
    header = getattr(message, 'header', None)
    if header is not None and hasattr(header, 'stamp'):
        return stamp_seconds(header)
    return log_time * 1e-9


def _flatten(value: Any, prefix: str, out: dict[str, float]) -> None:  # noqa: ANN401
    if isinstance(value, bool | int | float | np.integer | np.floating):
        out[prefix] = float(value)
    elif isinstance(value, bytes | bytearray | memoryview):  # uint8[] and byte[] fields
        for k, item in enumerate(bytes(value)):
            out[f'{prefix}[{k}]'] = float(item)
    elif isinstance(value, list | tuple | np.ndarray):
        for k, item in enumerate(value):
            _flatten(item, f'{prefix}[{k}]', out)
    elif hasattr(value, '__slots__') or hasattr(value, '__dict__'):
        fields = getattr(value, '__slots__', None) or list(vars(value))
        for field in fields:
            _flatten(getattr(value, field), f'{prefix}.{field}' if prefix else field, out)


def _write_csv(out: Path, times: FloatArray, messages: Sequence[Any]) -> int:
    """Every numeric field of ``messages`` (decoded, headers left out) as CSV rows."""
    rows = []
    for message in messages:
        flat: dict[str, float] = {}
        _flatten(message, '', flat)
        rows.append({k: v for k, v in flat.items() if not k.startswith('header.')})
    columns = list(dict.fromkeys(key for row in rows for key in row))  # every field, in order
    with out.open('x', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(['time', *columns])
        for t, row in zip(times, rows, strict=True):
            writer.writerow([repr(float(t)), *(repr(row.get(c, float('nan'))) for c in columns)])
    return len(rows)


def _table_values(topic: str, kind: str, message: Any) -> tuple[list[str], list[float]]:  # noqa: ANN401
    """A message's table columns and values (joint states, muscle forces)."""
    if kind == 'sensor_msgs/msg/JointState':
        names = list(message.name)
        if len(message.position):
            return names, list(message.position)
        columns = [f'{n}_force' if n.endswith(TRANSLATIONS) else f'{n}_moment' for n in names]
        return columns, list(message.effort)
    if kind == 'kinestream_msgs/msg/MuscleForces':
        columns = [*message.name, *message.actuator_name]
        return columns, [*message.force, *message.actuator_force]
    msg = f'{topic}: {kind} does not go into an OpenSim table; export it to .csv'
    raise BagError(msg)


def export_topic(bag: Path, topic: str, out: Path) -> int:
    """Write ``topic`` of ``bag`` to ``out`` (.mot, .sto or .csv); the rows written.

    Raises:
        BagError: no such topic or no message on it, a type that the chosen
            format cannot hold, or messages that change their columns.
        FileExistsError: ``out`` exists.

    """
    types = {t.name: t.type for t in bag_info(bag).topics}
    if topic not in types:
        msg = f'{bag}: no topic {topic} (has {", ".join(sorted(types))})'
        raise BagError(msg)
    decoded = list(read_decoded(bag, topics=[topic]))
    if not decoded:
        msg = f'{bag}: no message on {topic}'
        raise BagError(msg)
    times = np.array([_stamp(m, t) for _, t, m in decoded])
    messages = [m for _, _, m in decoded]
    suffix = out.suffix.lower()
    if suffix == '.csv':
        return _write_csv(out, times, messages)
    if suffix not in {'.mot', '.sto'}:
        msg = f'{out}: export to .mot, .sto or .csv'
        raise BagError(msg)
    columns, _ = _table_values(topic, types[topic], messages[0])
    data = []
    for message in messages:
        labels, values = _table_values(topic, types[topic], message)
        if labels != columns or len(values) != len(columns):
            msg = f'{bag}: {topic}: the columns change between messages, or a message has no values'
            raise BagError(msg)
        data.append(values)
    write_table(out, columns, times, np.array(data, dtype=np.float64), name=topic.strip('/'))
    return len(data)
