"""Signal primitives (pure functions over arrays): the one low-pass filter, runs, moving average,
zero crossings and refined extrema."""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, find_peaks, sosfiltfilt

from biofatigue.errors import ValidationError


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half-open ``[start, stop)`` sample intervals where ``mask`` is True."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (edges use the available samples)."""
    if n <= 1:
        return np.asarray(x, dtype=float)
    x = np.asarray(x, dtype=float)
    kernel = np.ones(n)
    num = np.convolve(x, kernel, mode="same")
    den = np.convolve(np.ones_like(x), kernel, mode="same")
    return num / den


def lowpass(values: np.ndarray, sampling_rate_hz: float, cutoff_hz: float, order: int, *,
            padding: str = "half") -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (forward and backward: no time shift).

    Parameters
    ----------
    values
        (T, ...) samples, filtered along axis 0.
    sampling_rate_hz
        Sampling rate (Hz).
    cutoff_hz
        Cut-off frequency (Hz), between 0 and the Nyquist frequency.
    order
        Butterworth filter order (applied forward and backward).
    padding
        ``"half"``: odd reflection of up to half the signal (at least scipy's length), as the
        OpenSim ID tool pads its coordinates, so the ends are not pulled towards zero (inverse
        dynamics). ``"short"``: scipy's default odd padding of ``3 (2 n_sections + 1)``
        samples (event detection, the generator's smoothing). The two give different values
        near the ends; each stage keeps the padding its results were validated with.

    Returns
    -------
    ndarray
        The filtered values, same shape as ``values``.

    Raises
    ------
    ValidationError
        ``cutoff_hz`` not between 0 and the Nyquist frequency, or an unknown ``padding``.
    """
    nyquist = sampling_rate_hz / 2.0
    if not 0 < cutoff_hz < nyquist:
        raise ValidationError("low-pass cut-off must lie between 0 and the Nyquist frequency",
                              column="lowpass_hz", expected=f"0 < f < {nyquist:g} Hz",
                              actual=f"{cutoff_hz:g} Hz")
    sos = butter(order, cutoff_hz, btype="low", fs=sampling_rate_hz, output="sos")
    if padding == "short":
        return sosfiltfilt(sos, values, axis=0)
    if padding != "half":
        raise ValidationError("unknown low-pass padding", column="padding", expected="half or short",
                              actual=padding)
    n = values.shape[0]
    padlen = min(n - 1, max(n // 2, 3 * (2 * len(sos) + 1)))
    return sosfiltfilt(sos, values, axis=0, padtype="odd", padlen=padlen)


def lowpass_if_possible(values: np.ndarray, sampling_rate_hz: float, cutoff_hz: float | None,
                        order: int = 2) -> np.ndarray:
    """:func:`lowpass` with scipy's short padding, or ``values`` unfiltered where it cannot run.

    No filter (``values`` as floats) for a ``cutoff_hz`` of None, <= 0 or >= the Nyquist
    frequency, and for fewer than 16 samples: the event detectors' rule, where a signal too
    short to filter is still searched for events.
    """
    x = np.asarray(values, dtype=float)
    if cutoff_hz is None or cutoff_hz <= 0 or cutoff_hz >= 0.5 * sampling_rate_hz or len(x) < 16:
        return x
    return lowpass(x, sampling_rate_hz, cutoff_hz, order, padding="short")


def falling_zero_crossing(x: np.ndarray, start: int, stop: int) -> float | None:
    """First crossing of ``x`` from > 0 to <= 0 in ``[start, stop)``, linearly interpolated."""
    stop = min(stop, len(x))
    for i in range(max(start, 0), stop - 1):
        if x[i] > 0.0 >= x[i + 1]:
            return i + x[i] / (x[i] - x[i + 1])
    return None


def rising_zero_crossing_before(x: np.ndarray, start: int, stop: int) -> float | None:
    """Last crossing of ``x`` from < 0 to >= 0 in ``[start, stop)``, linearly interpolated."""
    stop = min(stop, len(x))
    for i in range(stop - 2, max(start, 0) - 1, -1):
        if x[i] < 0.0 <= x[i + 1]:
            return i + (-x[i]) / (x[i + 1] - x[i])
    return None


def first_negative_peak(x: np.ndarray, start: int, stop: int, min_prominence: float) -> float | None:
    """First negative peak of ``x`` after its first falling zero crossing in ``[start, stop)``.

    A local minimum counts when its prominence (within the searched span) is at least
    ``min_prominence``; its place is refined by a parabola (samples). Without a zero crossing
    the search starts at ``start``; without a prominent minimum the most negative sample of the
    span is taken. None for an empty span.
    """
    stop = min(stop, len(x))
    zc = falling_zero_crossing(x, start, stop)
    lo = int(np.floor(zc)) if zc is not None else max(start, 0)
    if stop - lo < 1:
        return None
    seg = -np.asarray(x[lo:stop], dtype=float)
    # the span's ends count as higher than their neighbours only if the data say so
    peaks, _ = find_peaks(np.r_[-np.inf, seg, -np.inf], prominence=max(min_prominence, 0.0))
    if len(peaks) == 0:
        return refined_extremum(x, lo, stop, "min")
    i = int(peaks[0]) - 1 + lo
    return refined_extremum(x, i, i + 1, "min")


def refined_extremum(x: np.ndarray, start: int, stop: int, kind: str = "min") -> float | None:
    """Location of the min/max of ``x`` in ``[start, stop)`` refined by a parabola (samples)."""
    start, stop = max(start, 0), min(stop, len(x))
    if stop - start < 1:
        return None
    seg = x[start:stop]
    i = int(np.argmin(seg) if kind == "min" else np.argmax(seg)) + start
    if 0 < i < len(x) - 1:
        a, b, c = x[i - 1], x[i], x[i + 1]
        den = a - 2 * b + c
        if den != 0:
            return i + float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    return float(i)


def samples_and_times(positions, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(nearest samples, times) of fractional sample positions of events, ascending, one per
    sample (the times interpolated between the samples)."""
    n = len(time_s)
    x = np.asarray(positions, dtype=float)
    samples, first = np.unique(np.clip(np.floor(x + 0.5), 0, n - 1).astype(int), return_index=True)
    return samples, np.interp(x[first], np.arange(n), time_s)


def to_sample(position: float, n: int) -> int:
    """Nearest sample index of a fractional sample position, clipped to ``[0, n)``."""
    return int(np.clip(np.floor(position + 0.5), 0, n - 1))
