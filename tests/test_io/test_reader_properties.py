"""Issue 14: property-based tests of the readers (hypothesis). Random truncation, byte flips,
inserted NaN/inf, shuffled rows and shuffled columns of valid files never give a traceback (only
a ValidationError) and never a silently wrong table.

"Silently wrong" is checked where it can be decided: a truncated file reads as a prefix of the
original (all rows but a cut last one exact); an inserted NaN/inf is either refused, kept
visibly as NaN/inf at its cell, or repaired with a repair record, and no other value changes;
shuffled rows of a time series are refused; shuffled columns read the same values per column
name (or are refused where the format fixes the column order).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biofatigue.errors import ValidationError

SETTINGS = settings(max_examples=25, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
FS = 128.0


# ------------------------------------------------------------------------------ valid files
def _physilog(path: Path) -> Path:
    from biofatigue.datasets import write_physilog

    n = 200
    t = (np.arange(n) + 1) / FS
    gyr = np.column_stack([np.sin(t), np.cos(t), 0.1 * t])
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return write_physilog(path, t, gyr, acc, q, created="2022-01-01 09:00:00")


def _interim(path: Path) -> Path:
    from biofatigue.datasets import write_interim

    n = 200
    t = (np.arange(n) + 11) / FS
    gyr = np.column_stack([np.sin(t), np.cos(t), 0.1 * t])
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    return write_interim(path, t, gyr, acc, index=np.arange(10, 10 + n))


def _mot(path: Path) -> Path:
    from biofatigue.io import write_table

    t = np.arange(0, 0.3, 0.01)
    df = pd.DataFrame({"a": np.sin(t), "b": np.cos(t), "c": t ** 2}, index=pd.Index(t, name="time"))
    return write_table(path, df, in_degrees=True)


def _sto(path: Path) -> Path:
    from biofatigue.io import OrientationTable, write_orientations

    t = np.arange(0, 0.3, 0.01)
    ang = 0.3 * np.sin(t)
    q = np.stack([np.column_stack([np.cos(ang / 2), np.sin(ang / 2), 0 * t, 0 * t]),
                  np.column_stack([np.cos(ang / 3), 0 * t, np.sin(ang / 3), 0 * t])], axis=1)
    return write_orientations(path, OrientationTable(t, ["pelvis_imu", "torso_imu"], q))


def _strides(path: Path) -> Path:
    from biofatigue.consts import STRIDE_COLUMNS

    rows = []
    for i in range(6):
        row = {c: float(i + 1) for c in STRIDE_COLUMNS}
        row.update(foot="right", is_outlier=False, turning_step=False, stride_index=i)
        rows.append(row)
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def _read_sensor(path):
    from biofatigue.datasets import read_sensor_file

    return read_sensor_file(path, "SA")


def _read_table(path):
    from biofatigue.io import read_table

    return read_table(path)


def _read_orientations(path):
    from biofatigue.io import read_orientations

    return read_orientations(path)


def _read_strides(path):
    from biofatigue.events import read_strides_csv

    return read_strides_csv(path)


def _frame(result) -> pd.DataFrame:
    """The values a reader returned, as a time-indexed frame (for comparisons)."""
    if isinstance(result, pd.DataFrame):
        return result.reset_index(drop=True)
    if hasattr(result, "to_frame"):  # OrientationTable
        frame = result.to_frame()
        frame.columns = [f"{a}.{b}" for a, b in frame.columns]
        return frame
    data = result.data
    if "time_s" in data.columns:
        return data.set_index("time_s")
    return data


def _n_header(name: str, text: str) -> int:
    """Lines before the first data row."""
    lines = text.splitlines()
    if name in ("physilog",):
        return 7
    if name in ("interim", "strides"):
        return 1
    return next(i for i, line in enumerate(lines) if line.startswith("time")) + 1


READERS = {
    "physilog": (_physilog, _read_sensor, ","),
    "interim": (_interim, _read_sensor, ","),
    "mot": (_mot, _read_table, "\t"),
    "sto": (_sto, _read_orientations, "\t"),
    "strides": (_strides, _read_strides, ","),
}


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    root = tmp_path_factory.mktemp("orig")
    out = {}
    for name, (make, read, sep) in READERS.items():
        path = make(root / name / ("SA.csv" if name in ("physilog", "interim") else f"x.{name}"
                                   if name != "strides" else "s.csv"))
        out[name] = (path, _frame(read(path)))
    return out


def _read_mutated(name: str, originals, mutate):
    """Write mutate(original bytes) beside a copy and read it: (result or None, error or None)."""
    path, _ = originals[name]
    folder = Path(tempfile.mkdtemp())
    try:
        target = folder / path.name
        target.write_bytes(mutate(path.read_bytes()))
        try:
            return READERS[name][1](target), None, target.read_text(errors="replace")
        except ValidationError as exc:
            assert str(exc), "empty message"
            return None, exc, None
    finally:
        shutil.rmtree(folder, ignore_errors=True)


NAMES = st.sampled_from(sorted(READERS))


# -------------------------------------------------------------------------------- properties
@SETTINGS
@given(name=NAMES, cut=st.floats(0.0, 1.0))
def test_truncation_reads_a_prefix_or_is_refused(originals, name, cut):
    _, want = originals[name]
    result, _, _ = _read_mutated(name, originals, lambda b: b[: int(len(b) * cut)])
    if result is None:
        return
    got = _frame(result)
    assert list(got.columns) == list(want.columns)
    assert len(got) <= len(want)
    k = max(len(got) - 1, 0)  # the last row may be a cut one
    pd.testing.assert_frame_equal(got.iloc[:k], want.iloc[:k], check_exact=True, check_dtype=False)


@SETTINGS
@given(name=NAMES, where=st.floats(0.0, 1.0), bit=st.integers(0, 7))
def test_byte_flip_never_gives_a_traceback(originals, name, where, bit):
    def flip(b: bytes) -> bytes:
        data = bytearray(b)
        i = min(int(len(data) * where), len(data) - 1)
        data[i] ^= 1 << bit
        return bytes(data)

    result, _, _ = _read_mutated(name, originals, flip)
    if result is not None:
        got, want = _frame(result), originals[name][1]
        assert len(got) <= len(want) + 1  # a flipped newline may split a row or merge two


@SETTINGS
@given(name=NAMES, row=st.integers(0, 25), col=st.integers(1, 3),
       value=st.sampled_from(["nan", "NaN", "inf", "-inf", "1e400"]))
def test_inserted_nan_or_inf_is_refused_visible_or_repaired(originals, name, row, col, value):
    path, want = originals[name]
    sep = READERS[name][2]

    row = row % len(want)

    def insert(b: bytes) -> bytes:
        lines = b.decode().splitlines()
        i = _n_header(name, b.decode()) + row
        cells = lines[i].split(sep)
        n_cells = len(cells) - (cells[-1] == "")  # Physilog rows end with a comma
        c = 1 + (col - 1) % (n_cells - 1)
        cells[c] = ",".join([value] * 4) if name == "sto" else value
        lines[i] = sep.join(cells)
        return ("\n".join(lines) + "\n").encode()

    result, _, _ = _read_mutated(name, originals, insert)
    if result is None:
        return
    got = _frame(result)
    assert list(got.columns) == list(want.columns)
    if name in ("physilog", "interim"):
        # sensor files: rows are placed by time; a repaired or dropped sample needs a record
        if len(got) == len(want):  # same samples: only the inserted one may differ (repaired)
            a = np.column_stack([got.index.to_numpy(float), got.to_numpy(float)])
            b = np.column_stack([want.index.to_numpy(float), want.to_numpy(float)])
            rows = set(np.flatnonzero(~((a == b) | (np.isnan(a) & np.isnan(b))).all(axis=1)))
            assert rows <= {row}, f"values changed at other rows: {sorted(rows)[:5]}"
        else:  # a sample dropped at an edge: the others unchanged, at their times
            at = want.reindex(got.index)
            assert np.array_equal(got.to_numpy(float), at.to_numpy(float), equal_nan=True), "changed"
            rows = {"dropped"}
        if rows:
            assert result.repairs, "a value changed or a sample went without a repair record"
        return
    assert got.shape == want.shape
    a, b = got.to_numpy(), want.to_numpy()
    changed = ~((a == b) | (pd.isna(a) & pd.isna(b)))
    rows = set(np.flatnonzero(changed.any(axis=1)))
    assert rows <= {row}, f"values changed elsewhere: rows {sorted(rows)}"
    for v in a[row][changed[row]]:  # the inserted cell is visibly not a finite number
        assert not np.all(np.isfinite(np.asarray(pd.to_numeric(pd.Series([v]), errors="coerce"),
                                                 dtype=float))), v


@SETTINGS
@given(name=st.sampled_from(["physilog", "interim", "mot", "sto"]), seed=st.integers(0, 2**16))
def test_shuffled_rows_of_a_time_series_are_refused(originals, name, seed):
    def shuffle(b: bytes) -> bytes:
        lines = b.decode().splitlines()
        n = _n_header(name, b.decode())
        body = lines[n:]
        order = np.random.default_rng(seed).permutation(len(body))
        if np.all(order == np.arange(len(body))):
            order = order[::-1]
        return ("\n".join(lines[:n] + [body[i] for i in order]) + "\n").encode()

    result, error, _ = _read_mutated(name, originals, shuffle)
    assert result is None and error is not None


@SETTINGS
@given(name=NAMES, seed=st.integers(0, 2**16))
def test_shuffled_columns_read_the_same_values_or_are_refused(originals, name, seed):
    path, want = originals[name]
    sep = READERS[name][2]

    def shuffle(b: bytes) -> bytes:
        text = b.decode()
        lines = text.splitlines()
        n = _n_header(name, text)
        first = n - 1 if name not in ("physilog",) else 4  # physilog: group, name, unit rows too
        width = len(lines[n].rstrip(sep).split(sep))
        keep = 1 if name in ("mot", "sto") else 0  # time stays first where the format says so
        order = list(range(keep)) + list(keep + np.random.default_rng(seed).permutation(width - keep))
        out = lines[:first]
        for line in lines[first:]:
            cells = line.split(sep)
            tail = cells[width:]
            out.append(sep.join([cells[i] if i < len(cells) else "" for i in order] + tail))
        return ("\n".join(out) + "\n").encode()

    result, _, _ = _read_mutated(name, originals, shuffle)
    if result is None:
        return
    got = _frame(result)
    assert sorted(got.columns, key=str) == sorted(want.columns, key=str)
    pd.testing.assert_frame_equal(got[want.columns], want, check_exact=True, check_dtype=False)
