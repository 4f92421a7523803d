"""Sensor files -> OpenSense orientation table, with the orientation's source recorded.

For each sensor the orientation is, in order of preference (``source='auto'``):

1. the device's own quaternions, when the file is a raw Physilog export;
2. for an interim (cut) file, the device's quaternions of the same samples, taken from the raw
   recording of the same subject and visit (joined on the raw timestamps the cut file keeps, and
   checked by comparing the gyroscope samples);
3. otherwise an ``ahrs`` filter on gyroscope + accelerometer (:class:`OrientationFusion`).

Which one was used, per sensor, goes into the table's metadata and header.
"""

from __future__ import annotations

import logging
import os
import re
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biofatigue.consts import DEFAULT_IK_SENSORS, SENSOR_CODES, SENSOR_OPENSENSE_LABEL
from biofatigue.datasets._fusion import DEFAULT_FUSION_CONFIG, FusionConfig, OrientationFusion
from biofatigue.datasets._index import dataset_root_of_segment, raw_folder
from biofatigue.datasets._interim import INTERIM_HEADER, _is_interim_header, read_interim
from biofatigue.datasets._physilog import TITLE as PHYSILOG_TITLE, read_physilog
from biofatigue.datasets._recording import DEFAULT_READ_CONFIG, ReadConfig, SensorRecording, _slerp
from biofatigue.errors import ValidationError
from biofatigue.io import write_orientations, OrientationTable
from biofatigue.provenance import write_run_record

log = logging.getLogger(__name__)

ORIENTATION_SOURCES = ("auto", "raw", "ahrs")
_INTERIM_DIR = re.compile(r"^OG_(st|dt)_(control|fatigue|sit_to_stand)$")
#: The gyroscope of a cut file and of its raw recording must agree to this (rad/s; ~1e-3 deg/s,
#: above the printing precision of both files) for the join to count as the same samples.
JOIN_GYR_TOLERANCE_RAD_S = 2e-5


def read_sensor_file(path: str | os.PathLike, sensor: str | None = None, *,
                     config: ReadConfig = DEFAULT_READ_CONFIG, channels=None) -> SensorRecording:
    """Read a raw Physilog export or an interim file, whichever ``path`` is (by its first line).

    Parameters
    ----------
    path
        A Physilog ``<LOC>.csv`` export or a DUO-GAIT interim file.
    sensor
        Location code, passed to the reader; default: the file stem.
    config
        Reader repair limits (:class:`ReadConfig`).
    channels
        Column groups to read (``'gyr'``, ``'acc'``, ``'quat'``, ``'baro'``; None: all), passed
        to the reader: a command reads only what it uses.

    Returns
    -------
    SensorRecording

    Raises
    ------
    ValidationError
        A missing file, a first line that is neither format's header, or any reader error.
    """
    path = Path(path)
    if not path.is_file():
        raise ValidationError("sensor file not found", path=path)
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        first = fh.readline().rstrip("\r\n")
    if _is_interim_header(first):
        return read_interim(path, sensor, config=config, channels=channels)
    if not first.rstrip(",").startswith(PHYSILOG_TITLE):
        raise ValidationError("neither a Physilog export nor a DUO-GAIT interim file", path=path,
                              line=1, expected=f"{PHYSILOG_TITLE!r} or {INTERIM_HEADER!r}",
                              actual=repr(first[:80]))
    return read_physilog(path, sensor, config=config, channels=channels)


def raw_counterpart(path: str | os.PathLike) -> Path | None:
    """``ROOT/raw/OG_<v>_raw/<sub>/<LOC>.csv`` for ``ROOT/interim/OG_<v>_<cond>/<sub>/<LOC>.csv``, if it exists.

    Parameters
    ----------
    path
        A sensor file, normally an interim one in the DUO-GAIT layout.

    Returns
    -------
    Path or None
        The raw recording's file; None when ``path`` is not in that layout or the raw file does not
        exist.
    """
    path = Path(path).resolve()
    sub_dir, cond_dir = path.parent, path.parent.parent
    m = _INTERIM_DIR.match(cond_dir.name)
    if m is None or cond_dir.parent.name != "interim":
        return None
    raw = raw_folder(dataset_root_of_segment(sub_dir), m.group(1), sub_dir.name) / path.name
    return raw if raw.is_file() else None


def device_orientation_for_segment(segment: SensorRecording, raw: SensorRecording) -> tuple[np.ndarray, dict[str, Any]]:
    """The raw recording's quaternions at the samples of a cut segment.

    Joined on time (nearest raw sample within a quarter sample), checked on the gyroscope; rows
    the segment's reader inserted (repairs) are slerped from the raw recording.

    Parameters
    ----------
    segment
        A cut (interim) recording.
    raw
        The raw recording the segment was cut from, with device quaternions.

    Returns
    -------
    quaternions, provenance
        (N, 4) w-first quaternions at the segment's N samples, and a dict (``source``, ``filter``,
        ``file``, ``join``) saying where they come from.

    Raises
    ------
    ValidationError
        When the raw recording has no quaternions, the segment's time range is not inside the raw
        recording, the rates differ, samples do not match in time, or the gyroscope samples disagree
        (not the same recording).
    """
    if not raw.has_quaternions:
        raise ValidationError("raw recording has no quaternions", path=raw.path)
    if not np.isclose(segment.sampling_rate_hz, raw.sampling_rate_hz, rtol=1e-3):
        raise ValidationError("cut file and raw recording have different sampling rates", path=segment.path,
                              expected=f"{raw.sampling_rate_hz:g} Hz ({raw.path})", actual=f"{segment.sampling_rate_hz:g} Hz")
    t_seg, t_raw = segment.time_s, raw.time_s
    half = 0.5 / raw.sampling_rate_hz
    if t_seg[0] < t_raw[0] - half or t_seg[-1] > t_raw[-1] + half:
        raise ValidationError("cut file's time range is not inside the raw recording", path=segment.path,
                              expected=f"[{t_raw[0]:.5f}, {t_raw[-1]:.5f}] s ({raw.path})",
                              actual=f"[{t_seg[0]:.5f}, {t_seg[-1]:.5f}] s")
    j = np.clip(np.searchsorted(t_raw, t_seg), 1, len(t_raw) - 1)
    j = np.where(np.abs(t_raw[j - 1] - t_seg) <= np.abs(t_raw[j] - t_seg), j - 1, j)
    matched = np.abs(t_raw[j] - t_seg) <= 0.5 * half
    original = segment.sample_index >= 0 if segment.sample_index is not None else np.ones(len(t_seg), bool)
    unmatched = np.flatnonzero(original & ~matched)
    if unmatched.size:
        i = int(unmatched[0])
        raise ValidationError(f"{unmatched.size} samples of the cut file have no raw sample at the same time",
                              path=segment.path, line=i + 2, expected=f"a raw sample at t = {t_seg[i]:.5f} s ({raw.path})",
                              actual=f"nearest t = {t_raw[j[i]]:.5f} s")
    use = matched & original & (raw.sample_index[j] >= 0 if raw.sample_index is not None else True)
    diff = np.abs(segment.gyr_rad_s[use] - raw.gyr_rad_s[j[use]])
    if diff.size and diff.max() > JOIN_GYR_TOLERANCE_RAD_S:
        i = int(np.flatnonzero(use)[np.argmax(diff.max(axis=1))])
        raise ValidationError("cut file's gyroscope differs from the raw recording at the same time: not the same recording",
                              path=segment.path, line=i + 2,
                              expected=f"|gyr difference| <= {JOIN_GYR_TOLERANCE_RAD_S} rad/s vs {raw.path}",
                              actual=f"{diff.max():.3g} rad/s at t = {t_seg[i]:.5f} s")
    q_raw = raw.quaternions
    q = q_raw[j].copy()
    if (~use).any():
        q[~use] = _slerp(t_raw, q_raw, t_seg[~use])
    prov = {"source": "raw", "filter": "device (Physilog on-board fusion)", "file": str(raw.path),
            "join": f"raw rows {int(j[0])}..{int(j[-1])} matched on time"}
    return q, prov


@dataclass
class SensorOrientations:
    """Orientations of several sensors on one time base (before becoming an OpenSense table)."""

    time_s: np.ndarray
    sampling_rate_hz: float
    sensors: list[str]
    labels: list[str]
    quaternions: np.ndarray  # (T, S, 4) w-first
    provenance: dict[str, dict[str, Any]] = field(default_factory=dict)
    repairs: dict[str, list] = field(default_factory=dict)
    #: The recordings read (SI samples), so callers need not read the files again.
    recordings: dict[str, SensorRecording] = field(default_factory=dict, repr=False)

    def to_table(self):
        """The :class:`biofatigue.io.OrientationTable`, provenance in metadata and header."""
        meta = {"DataRate": repr(float(self.sampling_rate_hz))}
        lines = ["Orientations: sensor frame to its Earth frame (z up), quaternions w x y z."]
        for code, label in zip(self.sensors, self.labels):
            p = self.provenance[code]
            text = _header_safe(", ".join(f"{k} {v}" for k, v in p.items()))
            meta[f"orientation_source_{label}"] = p["source"]
            if p["source"] == "ahrs":
                gains = "/".join(f"{k}:{p[k]}" for k in ("gain", "k_P", "k_I", "noises") if k in p)
                meta[f"orientation_filter_{label}"] = _header_safe(f"{p['filter']} {gains} ahrs {p['ahrs_version']}")
            lines.append(f"{label} ({code}): {text}")
            n_rep = sum(r.n_samples for r in self.repairs.get(code, []))
            if n_rep:
                lines.append(f"{label} ({code}): {n_rep} samples repaired while reading")
        return OrientationTable(self.time_s, self.labels, self.quaternions, meta, "\n".join(lines))


def _header_safe(text: str) -> str:
    return text.replace("=", ":").replace("\n", " ")


def parse_labels(text: str | None) -> dict[str, str]:
    """``'SA=pelvis_imu,ST=torso_imu'`` -> dict, validated against the sensor codes.

    Parameters
    ----------
    text
        Comma-separated ``CODE=label`` entries (``--labels``); None or empty gives an empty dict.

    Returns
    -------
    dict
        ``{sensor code (upper case): OpenSense label}``.

    Raises
    ------
    ValidationError
        An entry without ``=``, with an unknown sensor code or with an empty label.
    """
    out: dict[str, str] = {}
    if not text:
        return out
    for item in text.split(","):
        if not item.strip():
            continue
        code, sep, label = item.partition("=")
        code, label = code.strip().upper(), label.strip()
        if not sep or code not in SENSOR_CODES or not label:
            raise ValidationError("bad --labels entry", column="labels", expected=f"CODE=label with CODE in {', '.join(SENSOR_CODES)}",
                                  actual=item)
        out[code] = label
    return out


def sensor_orientations(
    folder: str | os.PathLike,
    sensors=DEFAULT_IK_SENSORS,
    *,
    source: str = "auto",
    fusion: str = "madgwick",
    gain: float | None = None,
    fusion_config: FusionConfig = DEFAULT_FUSION_CONFIG,
    labels: dict[str, str] | None = None,
    raw_folder: str | os.PathLike | None = None,
    read_config: ReadConfig = DEFAULT_READ_CONFIG,
) -> SensorOrientations:
    """Orientations of the sensors in a subject folder (``<LOC>.csv`` raw or interim files).

    Parameters
    ----------
    folder
        Folder with one ``<LOC>.csv`` per sensor.
    sensors
        Location codes to use (default the lower-body set SA, ST, RL, LL, RF, LF).
    source
        ``'auto'`` (device quaternions where any raw file gives them, else fusion), ``'raw'``
        (device quaternions required), ``'ahrs'`` (always fuse).
    fusion, gain, fusion_config
        The ``ahrs`` filter (:class:`OrientationFusion`) used where fusion is needed.
    labels
        Overrides of :data:`biofatigue.consts.SENSOR_OPENSENSE_LABEL` (code -> label).
    raw_folder
        Where the raw recordings of an interim folder are; default: found from the DUO-GAIT layout.
    read_config
        Reader repair limits.

    Raises
    ------
    ValidationError
        A missing sensor file, sensors on different time bases (rate, length, start), a source that
        cannot be honoured, or any reader error.
    """
    folder = Path(folder)
    if source not in ORIENTATION_SOURCES:
        raise ValidationError("unknown orientation source", column="source", expected=" | ".join(ORIENTATION_SOURCES), actual=source)
    if not folder.is_dir():
        raise ValidationError("subject folder not found", path=folder)
    sensors = [s.strip().upper() for s in sensors]
    unknown = [s for s in sensors if s not in SENSOR_CODES]
    if unknown or not sensors:
        raise ValidationError("unknown sensor codes", column="sensors", expected=", ".join(SENSOR_CODES), actual=unknown or sensors)
    if len(set(sensors)) != len(sensors):
        raise ValidationError("sensor listed twice", column="sensors", expected="unique codes", actual=sensors)
    for s in sensors:
        p = folder / f"{s}.csv"
        if p.exists() and not p.is_file():
            raise ValidationError("a sensor file is not a regular file", path=p,
                                  expected=f"{s}.csv a Physilog export or cut file",
                                  actual="a folder" if p.is_dir() else "not a regular file")
    missing = [s for s in sensors if not (folder / f"{s}.csv").is_file()]
    if missing:
        raise ValidationError(f"sensor file(s) missing: {', '.join(s + '.csv' for s in missing)}", path=folder,
                              expected=", ".join(s + ".csv" for s in sensors),
                              actual=", ".join(sorted(p.name for p in folder.glob("*.csv"))) or "no .csv files")
    label_map = {**SENSOR_OPENSENSE_LABEL, **(labels or {})}
    out_labels = [label_map[s] for s in sensors]
    if len(set(out_labels)) != len(out_labels):
        raise ValidationError("two sensors get the same OpenSense label", column="labels", expected="unique labels",
                              actual=dict(zip(sensors, out_labels)))

    # orientations need the gyroscope and accelerometer (fusion, calibration) and, unless fused,
    # the device quaternions; not the 1 Hz barometer
    channels = ("gyr", "acc") if source == "ahrs" else ("gyr", "acc", "quat")
    recs = {s: read_sensor_file(folder / f"{s}.csv", s, config=read_config, channels=channels)
            for s in sensors}
    recs, trimmed = _common_time_span(recs, read_config or DEFAULT_READ_CONFIG)
    ref = recs[sensors[0]]
    _check_time_base(ref, recs)

    quats, prov = [], {}
    raw_problem: dict[str, str] = {}
    for s in sensors:
        rec = recs[s]
        q, p = None, None
        if source in ("auto", "raw"):
            if rec.has_quaternions:
                q, p = rec.quaternions, {"source": "raw", "filter": "device (Physilog on-board fusion)", "file": str(rec.path)}
            elif rec.source == "interim":
                raw_path = (Path(raw_folder) / f"{s}.csv") if raw_folder else raw_counterpart(rec.path)
                if raw_path is not None and Path(raw_path).is_file():
                    try:
                        raw = read_physilog(raw_path, s, config=read_config, channels=("gyr", "acc", "quat"))
                    except ValidationError as exc:
                        if source == "raw":
                            raise
                        # auto: an unusable raw recording (e.g. 0 bytes) does not block a valid
                        # cut file; its orientation is fused instead, and the provenance says why
                        log.warning("%s: raw recording not usable, orientation fused instead: %s",
                                    rec.path, exc)
                        raw, raw_problem[s] = None, str(exc)
                    if raw is not None and raw.has_quaternions:
                        q, p = device_orientation_for_segment(rec, raw)
                        p["segment_file"] = str(rec.path)
            if q is None and source == "raw":
                if rec.source == "raw":
                    raise ValidationError("no device quaternions for this sensor: the raw export has "
                                          "no quaternion columns", path=rec.path,
                                          expected="Quat W, Quat X, Quat Y, Quat Z columns (or --source auto|ahrs)",
                                          actual="a raw export without quaternions")
                raise ValidationError("no device quaternions for this sensor (no raw recording found)", path=rec.path,
                                      expected="a raw Physilog export with Quat columns (or --raw-folder)",
                                      actual="interim file only")
        if q is None:
            est = OrientationFusion(fusion, gain=gain, sampling_rate_hz=rec.sampling_rate_hz, config=fusion_config).run(rec)
            q, p = est.orientations_, {**est.provenance_, "file": str(rec.path)}
        log.debug("%s: orientation from %s", rec.path, p["source"])
        quats.append(np.asarray(q, dtype=float))
        prov[s] = {**p, **({"trimmed_samples": trimmed[s]} if s in trimmed else {}),
                   **({"raw_recording_unusable": raw_problem[s]} if s in raw_problem else {})}
    return SensorOrientations(time_s=ref.time_s.copy(), sampling_rate_hz=ref.sampling_rate_hz, sensors=sensors,
                              labels=out_labels, quaternions=np.stack(quats, axis=1), provenance=prov,
                              repairs={s: r.repairs for s, r in recs.items()}, recordings=recs)


def _common_time_span(recs: dict[str, SensorRecording], config: ReadConfig
                      ) -> tuple[dict[str, SensorRecording], dict[str, dict[str, int]]]:
    """Cut every sensor to the time span all of them cover (within a quarter sample).

    Returns the recordings and, per trimmed sensor, how many samples were cut at its start and
    end (for the provenance). More than ``config.max_trim_s`` from one sensor is an error.
    """
    rates = {round(r.sampling_rate_hz, 6) for r in recs.values()}
    if len(rates) != 1:  # _check_time_base names the sensor
        return recs, {}
    rate = next(iter(recs.values())).sampling_rate_hz
    start = max(float(r.time_s[0]) for r in recs.values())
    stop = min(float(r.time_s[-1]) for r in recs.values())
    # the sample nearest each edge stays: sensors within a quarter sample of each other
    # (_check_time_base's tolerance) may sit on either side of the span's edge
    half = 0.5 / rate
    out, trimmed = {}, {}
    for s, rec in recs.items():
        t = rec.time_s
        keep = (t >= start - half) & (t <= stop + half)
        n_start = int(np.argmax(keep)) if keep.any() else len(t)
        n_end = len(t) - n_start - int(keep.sum())
        if (n_start + n_end) / rate > config.max_trim_s or not keep.any():
            # name the sensor that limits the span (the short recording), not the one cut
            if n_end >= n_start or not keep.any():
                short = min(recs.values(), key=lambda r: float(r.time_s[-1]))  # ends first
            else:
                short = max(recs.values(), key=lambda r: float(r.time_s[0]))  # starts last
            if short is rec:
                short = next(r for r in recs.values() if r is not rec)
            raise ValidationError("the sensors' recordings do not cover the same time span "
                                  f"({short.path.name} is shorter than {rec.path.name})",
                                  path=short.path,
                                  expected=f"the span of {rec.path.name} ({t[0]:.3f}-{t[-1]:.3f} s) "
                                           f"within {config.max_trim_s:g} s",
                                  actual=f"{short.time_s[0]:.3f}-{short.time_s[-1]:.3f} s, "
                                         f"{len(short.time_s)} samples")
        if n_start or n_end:
            rec = dataclasses.replace(
                rec, data=rec.data[keep].reset_index(drop=True),
                sample_index=None if rec.sample_index is None else rec.sample_index[keep],
                notes=[*rec.notes, f"cut to the sensors' common time span: {n_start} samples at "
                                   f"the start, {n_end} at the end"])
            trimmed[s] = {"start": n_start, "end": n_end}
            log.info("%s: %d samples cut at the start, %d at the end (the other sensors' span)",
                     rec.path, n_start, n_end)
        out[s] = rec
    return out, trimmed


def _check_time_base(ref: SensorRecording, recs: dict[str, SensorRecording]) -> None:
    """All sensors: same rate, same number of samples, same timestamps within a quarter sample."""
    for s, rec in recs.items():
        if not np.isclose(rec.sampling_rate_hz, ref.sampling_rate_hz, rtol=1e-6):
            raise ValidationError("sensors have different sampling rates", path=rec.path,
                                  expected=f"{ref.sampling_rate_hz:g} Hz (as {ref.path.name})", actual=f"{rec.sampling_rate_hz:g} Hz")
        if rec.n_samples != ref.n_samples:
            raise ValidationError("sensors have different numbers of samples", path=rec.path,
                                  expected=f"{ref.n_samples} (as {ref.path.name})", actual=rec.n_samples)
        dt = np.abs(rec.time_s - ref.time_s)
        if dt.max() > 0.25 / ref.sampling_rate_hz:
            i = int(np.argmax(dt))
            raise ValidationError("sensors are not on the same time base", path=rec.path,
                                  expected=f"t = {ref.time_s[i]:.5f} s (as {ref.path.name})",
                                  actual=f"t = {rec.time_s[i]:.5f} s at sample {i}")


def convert_orientations(folder: str | os.PathLike, out_path: str | os.PathLike, sensors=DEFAULT_IK_SENSORS,
                         *, run_record: bool = True, **kwargs: Any) -> tuple[Path, SensorOrientations]:
    """Write the OpenSense orientation file (``.sto``) of a subject folder; see :func:`sensor_orientations`.

    With ``run_record`` a ``<out stem>.run.json`` beside it keeps the settings, package versions,
    per-sensor provenance and every repair.

    Returns the written path and the :class:`SensorOrientations` (with per-sensor provenance).

    Parameters
    ----------
    folder
        Subject folder with one ``<LOC>.csv`` per sensor (raw or interim files).
    out_path
        The orientation file (``.sto``) to write.
    sensors
        Location codes of the sensors to use (as in :func:`sensor_orientations`).
    run_record
        Also write the run record ``<out stem>.run.json`` beside the output.
    **kwargs
        Further keyword arguments of :func:`sensor_orientations`.

    Returns
    -------
    path, orientations
        The written ``.sto`` path and the :class:`SensorOrientations`.

    Raises
    ------
    ValidationError
        As :func:`sensor_orientations` and :func:`biofatigue.io.write_orientations`.
    """
    result = sensor_orientations(folder, sensors, **kwargs)
    path = Path(write_orientations(out_path, result.to_table()))
    if run_record:
        config = {"folder": str(folder), "sensors": list(result.sensors), "labels": list(result.labels),
                  **{k: (v if isinstance(v, (str, int, float, bool, type(None), dict)) else repr(v))
                     for k, v in kwargs.items()}}
        write_run_record(path.parent, config, seed=None, name=f"{path.stem}.run.json",
                         output=str(path), provenance=result.provenance,
                         repairs={s: [str(r) for r in reps] for s, reps in result.repairs.items()})
    return path, result
