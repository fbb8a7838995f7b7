"""EMG envelopes: band-pass, full-wave rectification, low-pass, normalisation.

The usual linear envelope of surface EMG: a zero-phase Butterworth band-pass
(20-450 Hz by default) removes movement artefacts and noise, the signal is
rectified, a zero-phase low-pass (6 Hz) gives its envelope, and each channel
is normalised to its largest value over the trial (no MVC trial here), so
envelopes and predicted activations compare in shape and timing, not in
amplitude.

The EMG channels of a capture are matched to model muscles by name: the
channel's muscle abbreviation (``GM``, ``BF``, ``RF``, ``VL``, ``TA``, ``PL``,
``Sol``, ``GasL`` as in ChgtDirection04.c3d) and its side (``Droit`` /
``Gauche``, ``R`` / ``L``, ``right`` / ``left``), against the muscles of
CusToM's legs or of OpenSim's gait models.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import butter, sosfilt, sosfiltfilt

from kinestream.core.errors import CaptureError

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.capture.records import Analogs

    FloatArray = npt.NDArray[np.float64]

LOG = logging.getLogger(__name__)
BAND = (20.0, 450.0)  # Hz
CUTOFF = 6.0  # Hz, of the envelope
ORDER = 4
#: EMG abbreviation -> name stems of the muscles it records (CusToM's, then OpenSim's).
MUSCLES: dict[str, tuple[str, ...]] = {
    'GM': ('GluteusMaximus', 'glut_max'),
    'BF': ('BicepsFemorisCaputLongum', 'bifemlh'),
    'RF': ('RectusFemoris', 'rect_fem'),
    'VL': ('VastusLateralis', 'vas_lat'),
    'VM': ('VastusMedialis', 'vas_med'),
    'TA': ('TibialisAnterior', 'tib_ant'),
    'PL': ('PeroneusLongus', 'per_long', 'PeroneusBrevis'),
    'Sol': ('Soleus', 'soleus'),
    'GasL': ('GastrocnemiusLateralis', 'lat_gas', 'Gastrocnemius'),
    'GasM': ('GastrocnemiusMedialis', 'med_gas', 'Gastrocnemius'),
    'ST': ('Semitendinosus', 'semiten'),
}
#: An EMG label ends in <muscle abbreviation>_<side> (``Voltage.GM_Droit``).
LABEL = re.compile(r'(?:^|[.\s_])([A-Za-z]+)[_ ]([A-Za-z]+)$')
SIDES = {'droit': 'r', 'gauche': 'l', 'r': 'r', 'l': 'l', 'right': 'r', 'left': 'l'}


def check_filters(rate: float, *, band: tuple[float, float], cutoff: float) -> None:
    """Refuse a band or cutoff that a sampling rate of ``rate`` Hz cannot carry.

    Raises:
        CaptureError: a band or cutoff not below the Nyquist frequency, or not positive.

    """
    nyquist = rate / 2
    if not (0 < band[0] < band[1] < nyquist and 0 < cutoff < nyquist):
        msg = f'EMG at {rate} Hz: band {band} Hz and cutoff {cutoff} Hz must be below {nyquist} Hz'
        raise CaptureError(msg)


def envelope(
    values: FloatArray,
    rate: float,
    *,
    labels: Sequence[str] | None = None,
    band: tuple[float, float] = BAND,
    cutoff: float = CUTOFF,
    order: int = ORDER,
) -> FloatArray:
    """Linear envelopes (S, C) of raw EMG (S, C) sampled at ``rate`` Hz, each peak 1.

    Raises:
        CaptureError: a channel with non-finite samples or no signal (named by
            ``labels``), a band or cutoff not below the Nyquist frequency, or
            too few samples to filter.

    """
    values = np.asarray(values, dtype=np.float64)
    names = list(labels) if labels is not None else [f'channel {c}' for c in range(values.shape[1])]
    check_filters(rate, band=band, cutoff=cutoff)
    bad = [names[c] for c in np.flatnonzero(~np.isfinite(values).all(axis=0))]
    if bad:
        msg = f'EMG channels {", ".join(bad)}: non-finite samples'
        raise CaptureError(msg)
    band_pass = butter(order, band, btype='bandpass', fs=rate, output='sos')
    low_pass = butter(order, cutoff, btype='lowpass', fs=rate, output='sos')
    try:
        rectified = np.abs(sosfiltfilt(band_pass, values, axis=0))
        smooth = sosfiltfilt(low_pass, rectified, axis=0)
    except ValueError as err:  # shorter than the filters' padding
        msg = f'EMG: {values.shape[0]} samples are too few to filter ({err})'
        raise CaptureError(msg) from err
    peak = smooth.max(axis=0)
    flat = [names[c] for c in np.flatnonzero(~(peak > 0))]
    if flat:
        msg = f'EMG channels {", ".join(flat)}: no signal'
        raise CaptureError(msg)
    return np.asarray(smooth / peak, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class EmgMatch:
    """An EMG channel and the model muscles it records."""

    channel: int  # column in the analogs
    label: str
    abbreviation: str
    side: str  # 'r' or 'l'
    muscles: tuple[int, ...]  # indices in the model's muscle names


def match_channels(labels: Sequence[str], names: Sequence[str]) -> list[EmgMatch]:
    """EMG channels among analog ``labels`` and the muscles of ``names`` each records.

    A label ends in ``<abbreviation>_<side>`` (``Voltage.GM_Droit``); it records
    every muscle whose name is a stem of its abbreviation, a number or not,
    and the side, as a suffix (``GluteusMaximus1_r``, ``glut_max2_r``) or as
    CusToM's models put it, a prefix (``RGluteusMaximus1``). Only channels
    with at least one such muscle are returned.
    """
    matches = []
    for channel, label in enumerate(labels):
        found = LABEL.search(label)
        if found is None:
            continue
        abbreviation, side = found.group(1), SIDES.get(found.group(2).lower())
        stems = MUSCLES.get(abbreviation)
        if side is None or stems is None:
            continue
        for stem in stems:  # the first stem the model has
            chosen = tuple(
                m
                for m, name in enumerate(names)
                if re.fullmatch(rf'{stem}\d*_{side}|{side.upper()}{stem}\d*', name)
            )
            if chosen:
                matches.append(EmgMatch(channel, label, abbreviation, side, chosen))
                break
    return matches


def emg_envelopes(
    analogs: Analogs, matches: Sequence[EmgMatch]
) -> tuple[FloatArray, FloatArray, list[EmgMatch]]:
    """Sample times (S,) s, envelopes (S, C') and the C' matched channels that have a signal.

    A channel with non-finite samples or no signal is left out, with a warning
    naming it; a band or cutoff the sampling rate cannot carry raises.

    Raises:
        CaptureError: the band or cutoff is not below the Nyquist frequency.

    """
    rate = analogs.sampling.rate
    check_filters(rate, band=BAND, cutoff=CUTOFF)
    kept, envelopes = [], []
    for match in matches:
        column = analogs.values[:, [match.channel]]
        try:
            envelopes.append(envelope(column, rate, labels=[match.label])[:, 0])
        except CaptureError as err:  # this channel's samples
            LOG.warning('%s: left out of the EMG comparison', err)
            continue
        kept.append(match)
    values = np.stack(envelopes, axis=1) if envelopes else np.zeros((len(analogs.values), 0))
    return analogs.sampling.times, values, kept


def emg_channels(labels: Sequence[str]) -> list[int]:
    """Indices of the analog ``labels`` naming an EMG channel, ``<muscle>_<side>`` (MUSCLES)."""
    found = [LABEL.search(label) for label in labels]
    return [
        k
        for k, match in enumerate(found)
        if match is not None and match.group(1) in MUSCLES and match.group(2).lower() in SIDES
    ]


class LiveEnvelope:
    """Causal linear envelopes of C channels, block after block, for a live view.

    The same band-pass, rectification and low-pass as :func:`envelope`, run
    forward only (filter states kept between blocks), so it lags the
    zero-phase offline envelope by the filters' group delay, and each sample
    is normalised by its channel's largest value up to it (the offline one by
    the trial's), so the way the stream is cut into blocks changes nothing. A
    non-finite sample gives NaN on its channel and restarts that channel's
    filters, so it is flagged and does not poison what follows.

    Raises:
        CaptureError: a band or cutoff that ``rate`` cannot carry.

    """

    def __init__(
        self,
        rate: float,
        channels: int,
        *,
        band: tuple[float, float] = BAND,
        cutoff: float = CUTOFF,
        order: int = ORDER,
    ) -> None:
        check_filters(rate, band=band, cutoff=cutoff)
        self._band = butter(order, band, btype='bandpass', fs=rate, output='sos')
        self._low = butter(order, cutoff, btype='lowpass', fs=rate, output='sos')
        self._state_band = np.zeros((self._band.shape[0], 2, channels))
        self._state_low = np.zeros((self._low.shape[0], 2, channels))
        self._peak = np.zeros(channels)  # the filters start at rest: nothing came before

    def update(self, block: FloatArray) -> FloatArray:
        """(S, C) envelopes of the next S samples (S, C) of raw EMG, peak so far 1."""
        block = np.asarray(block, dtype=np.float64)
        bad = ~np.isfinite(block)
        clean = np.where(bad, 0.0, block)
        band, self._state_band = sosfilt(self._band, clean, axis=0, zi=self._state_band)
        smooth, self._state_low = sosfilt(self._low, np.abs(band), axis=0, zi=self._state_low)
        broken = bad.any(axis=0)
        self._state_band[:, :, broken] = 0.0
        self._state_low[:, :, broken] = 0.0
        smooth = np.where(bad, np.nan, smooth)
        # each sample by the channel's peak up to it (causal), the blocks' split changing nothing
        seen = np.vstack([self._peak, np.where(bad, 0.0, smooth)])
        peaks = np.maximum.accumulate(seen, axis=0)[1:]
        self._peak = peaks[-1] if len(peaks) else self._peak
        with np.errstate(invalid='ignore', divide='ignore'):
            return np.asarray(np.where(peaks > 0, smooth / peaks, 0.0), dtype=np.float64)
