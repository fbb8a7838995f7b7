"""Records of a motion capture: markers, force plates, analog channels, segment poses and events.

Every array has time on axis 0. Positions are in metres and forces in newtons,
in the lab frame of the capture; times are seconds on the capture's own
timeline (the file's first frame and rate), never the wall clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    BoolArray = npt.NDArray[np.bool_]
    IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class Markers:
    """Marker trajectories.

    Attributes:
        labels: marker labels, length M, unique.
        positions: (F, M, 3) positions in the lab frame, m; NaN where invalid.
        residuals: (F, M) reconstruction residuals, m; NaN where unknown or invalid.
        valid: (F, M) true where the marker is reconstructed (all coordinates
            finite); computed from ``positions``.

    """

    labels: tuple[str, ...]
    positions: FloatArray
    residuals: FloatArray
    valid: BoolArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'valid', np.isfinite(self.positions).all(axis=2))


@dataclass(frozen=True, slots=True)
class SubSampling:
    """Timeline of a signal sampled faster than the point frames.

    The samples of point frame i are ``offsets[i]:offsets[i + 1]``.

    Attributes:
        rate: sample rate, Hz.
        times: (S,) sample times on the capture timeline, s.
        offsets: (F + 1,) index of the first sample of each point frame.

    """

    rate: float
    times: FloatArray
    offsets: IntArray

    def frame(self, index: int) -> slice:
        """Slice of the samples that belong to point frame ``index``."""
        return slice(int(self.offsets[index]), int(self.offsets[index + 1]))


@dataclass(frozen=True, slots=True)
class ForcePlate:
    """One force plate, in the lab frame.

    Attributes:
        name: plate name ("1", "2", ... for C3D; the force identifier for .mot).
        type: C3D FORCE_PLATFORM:TYPE (1 to 4), 0 for a plate without geometry.
        corners: (4, 3) corners of the plate surface, m; (0, 3) when unknown.
        force: (S, 3) ground reaction force (plate on subject), N.
        moment: (S, 3) moment of that force about the plate centre (mean of the
            corners; the lab origin when the corners are unknown), N m.
        center_of_pressure: (S, 3) centre of pressure, m; NaN where unloaded.
        free_moment: (S, 3) free moment about the centre of pressure, N m; NaN
            where unloaded.
        cop_valid: (S,) true where the normal force exceeds the loading threshold.
        origin: (3,) FORCE_PLATFORM:ORIGIN as the file gives it, on the
            plate's axes (from its corners) in the lab frame, m: the offset
            between the transducer's origin and the surface centre; None when
            the file gives none.

    """

    name: str
    type: int
    corners: FloatArray
    force: FloatArray
    moment: FloatArray
    center_of_pressure: FloatArray
    free_moment: FloatArray
    cop_valid: BoolArray
    origin: FloatArray | None = None


@dataclass(frozen=True, slots=True)
class ForcePlates:
    """Every force plate of a capture, on one sub-sampled timeline."""

    sampling: SubSampling
    plates: tuple[ForcePlate, ...]


@dataclass(frozen=True, slots=True)
class Analogs:
    """Analog channels (EMG, raw force-plate channels, ...).

    Attributes:
        sampling: timeline of the samples.
        labels: channel labels, length C, unique.
        units: SI unit of each channel ("V", "N", "N m", ...), length C.
        values: (S, C) values in those units.

    """

    sampling: SubSampling
    labels: tuple[str, ...]
    units: tuple[str, ...]
    values: FloatArray


@dataclass(frozen=True, slots=True)
class Rotations:
    """Poses of segments (a C3D file's ROTATION group), sub-sampled like the analogs.

    Attributes:
        sampling: timeline of the samples (ROTATION:RATIO samples per point frame).
        labels: segment labels, length R, unique.
        rotation: (S, R, 3, 3) orientation of each segment: its axes in the
            lab frame as columns; NaN where invalid.
        translation: (S, R, 3) origin of each segment in the lab frame, m;
            NaN where invalid.
        valid: (S, R) true where the file gives the segment's pose (its
            reliability is not negative); computed from ``rotation``.

    """

    sampling: SubSampling
    labels: tuple[str, ...]
    rotation: FloatArray
    translation: FloatArray
    valid: BoolArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'valid', np.isfinite(self.rotation).all(axis=(2, 3)))


@dataclass(frozen=True, slots=True)
class Events:
    """Events of a capture (foot strikes, foot offs, ...), in time order.

    Attributes:
        times: (E,) time of each event on the capture timeline, s.
        labels: what happened ("Foot Strike", "RHS", ...), length E.
        contexts: where ("Left", "Right", "General", ...), "" when the file
            gives none, length E.
        descriptions: free text about each event, "" when none, length E.
        subjects: the subject of each event, "" when none, length E.

    """

    times: FloatArray
    labels: tuple[str, ...]
    contexts: tuple[str, ...]
    descriptions: tuple[str, ...]
    subjects: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Capture:
    """A whole capture: markers at the point rate, plates and analogs sub-sampled.

    Attributes:
        source: the file the capture was read from.
        point_rate: marker frame rate, Hz.
        first_frame: index of the file's first frame in the acquisition (C3D
            header first frame, 0-based); frame i is at (first_frame + i) / point_rate
            for a C3D file.
        frame_times: (F,) time of each point frame on the capture timeline, s.
        markers: marker trajectories.
        force_plates: force plates, or None when the capture has none.
        analogs: analog channels, or None when the capture has none.
        rotations: segment poses, or None when the capture has none.
        events: events, or None when the capture has none.

    """

    source: Path
    point_rate: float
    first_frame: int
    frame_times: FloatArray
    markers: Markers
    force_plates: ForcePlates | None
    analogs: Analogs | None
    rotations: Rotations | None = None
    events: Events | None = None

    @property
    def n_frames(self) -> int:
        """Number of point frames F."""
        return int(self.frame_times.shape[0])


def unique_labels(labels: list[str]) -> tuple[str, ...]:
    """Make labels unique: the k-th repetition of a label gets the suffix ``#k``."""
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        count = seen.get(label, 0) + 1
        seen[label] = count
        out.append(label if count == 1 else f'{label}#{count}')
    return tuple(out)


def uniform_sampling(frame_times: FloatArray, rate: float, per_frame: int) -> SubSampling:
    """Sub-sampling with ``per_frame`` samples at ``rate`` from each frame time."""
    n_frames = frame_times.shape[0]
    times = (frame_times[:, None] + np.arange(per_frame)[None, :] / rate).reshape(-1)
    offsets = np.arange(n_frames + 1, dtype=np.int64) * per_frame
    return SubSampling(rate=rate, times=times, offsets=offsets)


def windowed_sampling(
    frame_times: FloatArray, sample_times: FloatArray
) -> tuple[SubSampling, slice]:
    """Assign each sample to the point frame whose interval holds it.

    Returns the sub-sampling and the slice of the kept samples.

    Frame i holds the samples with ``t_i - h/2 <= t < t_{i+1} - h/2``, h the
    sample period, so that times rounded in the file still land in their
    frame. Samples before the first frame or after the last are left out, but
    for those that interpolating at the end frames needs: the first frame also
    holds the last sample before it, the last frame the first sample at or
    after its time, when the signal has them.
    """
    if sample_times.shape[0] < 2:  # noqa: PLR2004 - a rate needs two samples
        msg = 'a sub-sampled signal needs at least two samples'
        raise ValueError(msg)
    rate = float((sample_times.shape[0] - 1) / (sample_times[-1] - sample_times[0]))
    point_period = (
        float(np.median(np.diff(frame_times))) if frame_times.shape[0] > 1 else 1.0 / rate
    )
    half = 0.5 / rate
    edges = np.append(frame_times, frame_times[-1] + point_period) - half
    offsets = np.searchsorted(sample_times, edges, side='left').astype(np.int64)
    n_samples = sample_times.shape[0]
    if 0 < offsets[0] < n_samples and sample_times[offsets[0]] > frame_times[0]:
        offsets[0] -= 1
    if 0 < offsets[-1] < n_samples and sample_times[offsets[-1] - 1] < frame_times[-1]:
        offsets[-1] += 1
    first, last = int(offsets[0]), int(offsets[-1])
    kept = slice(first, last)
    return SubSampling(rate=rate, times=sample_times[kept], offsets=offsets - first), kept
