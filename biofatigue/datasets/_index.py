"""Index of a DUO-GAIT tree (cheap: line counts and first/last rows only) and ``subject_info.csv``.

Layout::

    ROOT/raw/subject_info.csv
    ROOT/raw/OG_{st,dt}_raw/<sub>/<LOC>.csv                                  (Physilog exports)
    ROOT/interim/OG_{st,dt}_{control,fatigue,sit_to_stand}/<sub>/<LOC>.csv   (cut files)
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from biofatigue import consts
from biofatigue.consts import SENSOR_CODES
from biofatigue.datasets._interim import INTERIM_HEADER, _is_interim_header
from biofatigue.datasets._physilog import N_HEADER_LINES, TITLE, read_physilog_header
from biofatigue.errors import ValidationError
from biofatigue.io import read_csv_strict

log = logging.getLogger(__name__)

INDEX_COLUMNS = ("subject", "visit", "condition", "sensor", "kind", "path", "n_samples",
                 "sampling_rate_hz", "t_start_s", "t_end_s", "duration_s", "problem")
SUBJECT_INFO_COLUMNS = consts.SUBJECT_INFO_COLUMNS
PHYSIOLOGY_COLUMNS = consts.SUBJECT_PHYSIOLOGY_COLUMNS
_TEXT_COLUMNS = ("sub", "sex", "dual_task_visit")
_EMPTY = ("", "NA", "NaN", "nan", "n/a", "N/A")
_RAW_DIR = re.compile(r"^OG_(st|dt)_raw$")
_INTERIM_DIR = re.compile(r"^OG_(st|dt)_(control|fatigue|sit_to_stand)$")


def raw_folder(root: str | os.PathLike, visit: str, subject: str) -> Path:
    """``ROOT/raw/OG_<visit>_raw/<subject>``: a visit's continuous Physilog recordings."""
    return Path(root) / "raw" / f"OG_{visit}_raw" / subject


def segment_folder(root: str | os.PathLike, visit: str, segment: str, subject: str) -> Path:
    """``ROOT/interim/OG_<visit>_<segment>/<subject>``: the cut files of one segment
    (``control``, ``fatigue``, ``sit_to_stand``) of a visit."""
    return Path(root) / "interim" / f"OG_{visit}_{segment}" / subject


def dataset_root_of_segment(folder: str | os.PathLike) -> Path:
    """The dataset root of a segment folder (``segment_folder``'s inverse)."""
    return Path(folder).parent.parent.parent


def _count_lines(path: Path, chunk_bytes: int = 1 << 20) -> int:
    """Number of lines (a last line without newline counts), by counting bytes: no parsing."""
    n = 0
    last = b""
    with open(path, "rb") as fh:
        while chunk := fh.read(chunk_bytes):
            n += chunk.count(b"\n")
            last = chunk
    if last and not last.endswith(b"\n"):
        n += 1
    return n


def _tail_lines(path: Path, n_bytes: int = 4096) -> list[str]:
    """The lines of a file's last ``n_bytes`` (cheap: no parsing of the rest)."""
    with open(path, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        fh.seek(max(0, fh.tell() - n_bytes))
        return fh.read().decode("utf-8", errors="replace").splitlines()


def _has_value(line: str) -> bool:
    return bool(line.strip(", \t"))


def _trailing_empty_lines(path: Path) -> int:
    """Lines after the last one with a value (blank, or only commas), as the readers drop them."""
    n = 0
    for line in reversed(_tail_lines(path)):
        if _has_value(line):
            break
        n += 1
    return n


def _last_line(path: Path) -> str:
    lines = [x for x in _tail_lines(path) if _has_value(x)]
    return lines[-1] if lines else ""


def _line(path: Path, lineno: int) -> str:
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        for i, line in enumerate(fh, start=1):
            if i == lineno:
                return line.rstrip("\r\n")
    return ""


def sensor_file_stats(path: str | os.PathLike) -> dict:
    """Kind, sample count, rate and time span of one sensor file without parsing its data.

    ``duration_s = t_end - t_start + 1/rate`` (the span the samples cover).

    Parameters
    ----------
    path
        A Physilog export or a DUO-GAIT interim file.

    Returns
    -------
    dict
        ``kind`` (``raw`` or ``interim``), ``n_samples``, ``sampling_rate_hz`` (from the header, or
        for interim files from the first and last rows' index and time), ``t_start_s``, ``t_end_s``,
        ``duration_s``.

    Raises
    ------
    ValidationError
        When the file is neither a Physilog export nor an interim file, has no data rows, or its
        first/last rows are not numeric.
    """
    path = Path(path)
    first = _line(path, 1)
    if first.rstrip(",") == TITLE:
        header = read_physilog_header(path)
        kind, skip, time_field, rate = "raw", N_HEADER_LINES, 0, header["sampling_rate_hz"]
    elif _is_interim_header(first):
        kind, skip, time_field, rate = "interim", 1, 1, None
    else:
        raise ValidationError("not a Physilog export nor an interim file", path=path, line=1,
                              expected=f"{TITLE!r} or {INTERIM_HEADER!r}", actual=repr(first))
    n = _count_lines(path) - skip - _trailing_empty_lines(path)
    if n < 1:
        raise ValidationError("no data rows", path=path, line=skip + 1)
    head, tail = _line(path, skip + 1).split(","), _last_line(path).split(",")
    try:
        t0, t1 = float(head[time_field]), float(tail[time_field])
        if rate is None:
            i0, i1 = float(head[0]), float(tail[0])
            rate = (i1 - i0) / (t1 - t0) if t1 > t0 else float("nan")
            if np.isfinite(rate) and abs(rate - round(rate)) < 1e-3 * rate:
                rate = float(round(rate))
    except (ValueError, IndexError) as exc:
        raise ValidationError("first or last data row not numeric", path=path, line=skip + 1,
                              expected="numbers", actual=f"{head[:3]} ... {tail[:3]}") from exc
    duration = t1 - t0 + (1.0 / rate if rate and np.isfinite(rate) else 0.0)
    return {"kind": kind, "n_samples": int(n), "sampling_rate_hz": float(rate),
            "t_start_s": t0, "t_end_s": t1, "duration_s": float(duration)}


def index_dataset(root: str | os.PathLike, *, strict: bool = False) -> pd.DataFrame:
    """List every sensor file of a DUO-GAIT tree with its sample count and duration.

    Parameters
    ----------
    root
        The dataset root (holding ``raw/`` and/or ``interim/``).
    strict
        Raise on the first unreadable file; default: list it with its ``problem`` and go on.

    Returns
    -------
    pandas.DataFrame
        One row per file, columns :data:`INDEX_COLUMNS` (``condition`` is ``raw`` for raw
        recordings), sorted by subject, visit, condition, sensor. ``attrs['skipped']`` lists
        ``.csv`` files that do not fit the layout (each also logged).
    """
    root = Path(root)
    if not root.is_dir():
        raise ValidationError("dataset root is not a folder", path=root)
    if not (root / "raw").is_dir() and not (root / "interim").is_dir():
        raise ValidationError("not a DUO-GAIT root", path=root, expected="raw/ and/or interim/ folders",
                              actual=sorted(p.name for p in root.iterdir())[:10])
    rows, skipped = [], []
    for top in ("raw", "interim"):
        base = root / top
        if not base.is_dir():
            continue
        for csv in sorted(base.rglob("*.csv")):
            rel = csv.relative_to(base).parts
            if top == "raw" and rel == ("subject_info.csv",):
                continue
            match = None
            if len(rel) == 3:
                match = (_RAW_DIR if top == "raw" else _INTERIM_DIR).match(rel[0])
            if match is None or csv.stem not in SENSOR_CODES:
                skipped.append(str(csv))
                log.warning("not a DUO-GAIT sensor file (layout %s/OG_*/<sub>/<LOC>.csv): %s", top, csv)
                continue
            visit = match.group(1)
            condition = "raw" if top == "raw" else match.group(2)
            row = {"subject": rel[1], "visit": visit, "condition": condition, "sensor": csv.stem,
                   "path": str(csv), "problem": ""}
            try:
                row.update(sensor_file_stats(csv))
            except (ValidationError, OSError, UnicodeDecodeError) as exc:
                if strict:
                    raise
                log.warning("%s", exc)
                row.update(kind="?", n_samples=0, sampling_rate_hz=np.nan, t_start_s=np.nan,
                           t_end_s=np.nan, duration_s=np.nan, problem=str(exc))
            rows.append(row)
    frame = pd.DataFrame(rows, columns=list(INDEX_COLUMNS))
    frame = frame.astype({"n_samples": "int64", "sampling_rate_hz": "float64", "t_start_s": "float64",
                          "t_end_s": "float64", "duration_s": "float64"})
    order = {s: i for i, s in enumerate(SENSOR_CODES)}
    frame = frame.sort_values(["subject", "visit", "condition", "sensor"],
                              key=lambda c: c.map(order) if c.name == "sensor" else c).reset_index(drop=True)
    frame.attrs["root"] = str(root)
    frame.attrs["skipped"] = skipped
    return frame


def summarize_index(index: pd.DataFrame) -> pd.DataFrame:
    """Per subject/visit/condition: sensors present, sample counts, duration, problems.

    Parameters
    ----------
    index
        One row per sensor file, with columns ``subject``, ``visit``, ``condition``, ``sensor``,
        ``n_samples``, ``duration_s`` and ``problem`` (``""`` when none).

    Returns
    -------
    DataFrame
        One row per subject/visit/condition: ``n_sensors``, ``sensors`` (space-separated),
        ``n_samples_min``, ``n_samples_max``, ``duration_s`` (the longest), ``problems`` (number of
        files with a problem).
    """
    if index.empty:
        return pd.DataFrame(columns=["subject", "visit", "condition", "n_sensors", "sensors",
                                     "n_samples_min", "n_samples_max", "duration_s", "problems"])
    g = index.groupby(["subject", "visit", "condition"], sort=True)
    out = g.agg(
        n_sensors=("sensor", "size"),
        sensors=("sensor", lambda s: " ".join(s)),
        n_samples_min=("n_samples", "min"),
        n_samples_max=("n_samples", "max"),
        duration_s=("duration_s", "max"),
        problems=("problem", lambda p: int((p != "").sum())),
    ).reset_index()
    return out


def read_subject_info(path: str | os.PathLike, *, require_physiology: bool = True) -> pd.DataFrame:
    """Read ``raw/subject_info.csv`` into typed columns.

    Parameters
    ----------
    path
        The CSV file.
    require_physiology
        Also require the lactate / heart-rate / time-to-fatigue / Borg columns of both visits
        (:data:`PHYSIOLOGY_COLUMNS`); default True.

    Returns
    -------
    pandas.DataFrame
        ``sub``, ``sex``, ``dual_task_visit`` as strings (the coding of ``dual_task_visit`` is not
        documented, so it is not interpreted); every other documented column float64 (empty cells
        NaN); extra columns kept as read. Index: ``sub``.

    Raises
    ------
    ValidationError
        Missing columns (all named), a duplicated or empty ``sub``, a non-numeric cell (file line
        and column).
    """
    path = Path(path)
    if not path.is_file():
        raise ValidationError("subject info file not found", path=path)

    raw = read_csv_strict(path, what="subject info", dtype=str, keep_default_na=False,
                          skipinitialspace=True)
    raw.columns = [c.strip() for c in raw.columns]
    required = SUBJECT_INFO_COLUMNS + (PHYSIOLOGY_COLUMNS if require_physiology else ())
    missing = [c for c in required if c not in raw.columns]
    if missing:
        raise ValidationError(f"subject info lacks {len(missing)} column(s): {', '.join(missing)}",
                              path=path, line=1, expected=", ".join(required), actual=", ".join(raw.columns))
    out = pd.DataFrame(index=raw.index)
    documented = SUBJECT_INFO_COLUMNS + PHYSIOLOGY_COLUMNS
    for col in raw.columns:
        text = raw[col].str.strip()
        if col in _TEXT_COLUMNS:
            out[col] = text.astype("string")
            continue
        empty = text.isin(_EMPTY)
        num = pd.to_numeric(text.where(~empty), errors="coerce")
        bad = num.isna() & ~empty
        if col not in documented:
            # an undocumented column: numeric when every filled cell parses, else kept as text
            out[col] = text.astype("string") if bad.any() else num.astype("float64")
            continue
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise ValidationError("not a number", path=path, line=i + 2, column=col,
                                  expected="a number or an empty cell", actual=repr(raw[col].iloc[i]))
        out[col] = num.astype("float64")
    subs = out["sub"]
    if (subs.fillna("") == "").any():
        i = int(np.flatnonzero((subs.fillna("") == "").to_numpy())[0])
        raise ValidationError("empty subject id", path=path, line=i + 2, column="sub")
    dup = subs[subs.duplicated()]
    if len(dup):
        raise ValidationError("subject listed twice", path=path, column="sub", expected="unique ids",
                              actual=list(dup))
    return out.set_index("sub", drop=False)
