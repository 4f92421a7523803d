"""Bad input: each case is repaired and counted, or refused with a ValidationError naming where."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from biofatigue.datasets import ReadConfig, read_interim, read_physilog, sensor_orientations, write_interim, write_physilog
from biofatigue.errors import ValidationError

from datasets_helpers import CREATED, FS, known_signal

FIRST_DATA_LINE = 8


def _raw(tmp_path, sig, name="SA.csv"):
    return write_physilog(tmp_path / name, sig.time_s, sig.gyr_rad_s, sig.acc_m_s2, sig.quaternions, created=CREATED)


def _edit_lines(path, edit):
    lines = path.read_text().splitlines(keepends=True)
    lines = edit(lines)
    path.write_text("".join(lines))


def _drop_rows(path, first_row, n, header_lines=7, fix_total=True):
    """Remove data rows [first_row, first_row + n) (0-based) and keep the header count honest."""
    def edit(lines):
        i = header_lines + first_row
        out = lines[:i] + lines[i + n:]
        if fix_total and header_lines == 7:
            total = len(out) - 7
            out[2] = f"Total data points: {total}\n"
        return out
    _edit_lines(path, edit)


def test_short_gap_interpolated_and_counted(tmp_path, signal, caplog):
    path = _raw(tmp_path, signal)
    _drop_rows(path, 500, 3)
    with caplog.at_level(logging.WARNING):
        rec = read_physilog(path)
    assert len(rec.repairs) == 1
    rep = rec.repairs[0]
    assert (rep.kind, rep.n_samples, rep.line) == ("gap", 3, FIRST_DATA_LINE + 500)
    assert rec.n_samples == len(signal.time_s)  # the 3 samples are back ...
    np.testing.assert_array_equal(rec.sample_index[500:503], -1)  # ... marked as inserted
    np.testing.assert_allclose(rec.time_s, signal.time_s, atol=1e-5)
    # interpolated values are close to the truth on this smooth signal
    np.testing.assert_allclose(rec.gyr_rad_s[500:503], signal.gyr_rad_s[500:503], atol=2e-3)
    np.testing.assert_allclose(np.abs(np.sum(rec.quaternions[500:503] * signal.quaternions[500:503], axis=1)), 1, atol=1e-5)
    assert "repaired" in caplog.text and "gap" in caplog.text


def test_long_gap_is_an_error_naming_file_line_time(tmp_path, signal):
    path = _raw(tmp_path, signal)
    _drop_rows(path, 600, 6)  # limit is 5
    with pytest.raises(ValidationError) as exc:
        read_physilog(path)
    e = exc.value
    assert e.path == str(path) and e.line == FIRST_DATA_LINE + 600
    assert "6 missing samples" in str(e) and f"{signal.time_s[599]:.5f}" in str(e)
    # a stricter limit makes the short gap an error too
    path2 = _raw(tmp_path, signal, "ST.csv")
    _drop_rows(path2, 600, 2)
    with pytest.raises(ValidationError):
        read_physilog(path2, config=ReadConfig(max_gap_samples=1))


def test_short_nan_run_interpolated_long_run_error(tmp_path, signal):
    path = _raw(tmp_path, signal)

    def blank(rows):
        def edit(lines):
            for r in rows:
                f = lines[7 + r].split(",")
                f[1:4] = ["", "", ""]  # gyro cells empty
                lines[7 + r] = ",".join(f)
            return lines
        return edit

    _edit_lines(path, blank([300, 301]))
    rec = read_physilog(path)
    assert [(r.kind, r.n_samples, r.line) for r in rec.repairs] == [("nan", 2, FIRST_DATA_LINE + 300)]
    assert np.isfinite(rec.gyr_rad_s).all()
    np.testing.assert_allclose(rec.gyr_rad_s[300:302], signal.gyr_rad_s[300:302], atol=2e-3)
    # only the empty cells are filled: the same rows' accelerometer and quaternion are the file's
    ref = read_physilog(_raw(tmp_path / "ref", signal))
    np.testing.assert_array_equal(rec.acc_m_s2, ref.acc_m_s2)
    np.testing.assert_array_equal(rec.quaternions, ref.quaternions)
    np.testing.assert_array_equal(rec.sample_index[300:302], -1)

    path2 = _raw(tmp_path, signal, "LF.csv")
    _edit_lines(path2, blank(range(400, 406)))
    with pytest.raises(ValidationError) as exc:
        read_physilog(path2)
    assert exc.value.line == FIRST_DATA_LINE + 400 and "6 consecutive rows" in str(exc.value)


def test_non_unit_quaternion_renormalised_or_refused(tmp_path, signal):
    q = signal.quaternions.copy()
    q[200] *= 1.01   # within the 0.05 tolerance: renormalised, counted
    q[201] *= 0.98
    path = write_physilog(tmp_path / "RL.csv", signal.time_s, signal.gyr_rad_s, signal.acc_m_s2, q, created=CREATED)
    rec = read_physilog(path)
    assert [(r.kind, r.n_samples, r.line) for r in rec.repairs] == [("quat_norm", 2, FIRST_DATA_LINE + 200)]
    np.testing.assert_allclose(np.linalg.norm(rec.quaternions, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(rec.quaternions[200], signal.quaternions[200], atol=1e-6)
    q[300] *= 1.2    # beyond tolerance
    path = write_physilog(tmp_path / "LL.csv", signal.time_s, signal.gyr_rad_s, signal.acc_m_s2, q, created=CREATED)
    with pytest.raises(ValidationError) as exc:
        read_physilog(path)
    assert exc.value.line == FIRST_DATA_LINE + 300 and "unit quaternion" in str(exc.value)


@pytest.mark.parametrize("lineno, bad, words", [
    (1, "Gait Up - Physilog export\n", "header"),
    (3, "Total points: 12\n", "header"),
    (5, "Zeit [128 hz],Gyro [128 hz],,,\n", "header"),
    (6, "Time,Gyro X,Gyro Y,Accel X,Accel Y,Accel Z,Pressure,Temperature,Quat W,Quat X,Quat Y,Quat Z,\n", "Gyro Z"),
    (7, "[s],[rpm],[deg/s],[deg/s],[g],[g],[g],[mBar],[degree C],[],[],[],[],\n", "unit"),
])
def test_wrong_header_names_file_line_expected_actual(tmp_path, signal, lineno, bad, words):
    path = _raw(tmp_path, signal)
    _edit_lines(path, lambda lines: lines[:lineno - 1] + [bad] + lines[lineno:])
    with pytest.raises(ValidationError) as exc:
        read_physilog(path)
    e = exc.value
    assert e.path == str(path) and e.line == lineno and words in str(e)
    assert e.actual is not None and e.expected is not None


def test_wrong_interim_header_and_non_numeric_cell(tmp_path):
    sig = known_signal(3.0, t0_s=10.0)
    path = write_interim(tmp_path / "SA.csv", sig.time_s, sig.gyr_rad_s, sig.acc_m_s2, index=np.arange(len(sig.time_s)) + 1280)
    _edit_lines(path, lambda lines: [",time,GyrX,GyrY,GyrZ,AccX,AccY,AccZ\n"] + lines[1:])
    with pytest.raises(ValidationError) as exc:
        read_interim(path)
    assert exc.value.line == 1 and "timestamp" in str(exc.value.expected)
    path = write_interim(tmp_path / "ST.csv", sig.time_s, sig.gyr_rad_s, sig.acc_m_s2, index=np.arange(len(sig.time_s)) + 1280)

    def bad_cell(lines):
        fields = lines[50].split(",")
        fields[3] = "x1.2"  # line 51: GyrY not a number
        lines[50] = ",".join(fields)
        return lines

    _edit_lines(path, bad_cell)
    with pytest.raises(ValidationError) as exc:
        read_interim(path)
    assert exc.value.line == 51 and "x1.2" in str(exc.value)


def test_total_points_mismatch_and_rate_mismatch(tmp_path, signal):
    path = _raw(tmp_path, signal)
    _drop_rows(path, len(signal.time_s) - 10, 10, fix_total=False)  # truncated file
    with pytest.raises(ValidationError) as exc:
        read_physilog(path)
    assert exc.value.line == 3 and "Total data points" in str(exc.value)
    # a file that says 128 Hz but is sampled at 100 Hz
    t = np.arange(500) / 100.0
    path = write_physilog(tmp_path / "RF.csv", t, np.zeros((500, 3)), np.tile([0, 0, 9.8], (500, 1)), created=CREATED)
    with pytest.raises(ValidationError) as exc:
        read_physilog(path)
    assert "sampling rate" in str(exc.value) and "100.000 Hz" in str(exc.value)


def _folder(tmp_path, sigs):
    folder = tmp_path / "sub_01"
    for code, sig in sigs.items():
        write_physilog(folder / f"{code}.csv", sig.time_s, sig.gyr_rad_s, sig.acc_m_s2, sig.quaternions, created=CREATED)
    return folder


def test_missing_sensor_file(tmp_path):
    sig = known_signal(3.0)
    folder = _folder(tmp_path, {"SA": sig, "ST": sig})
    with pytest.raises(ValidationError) as exc:
        sensor_orientations(folder, ["SA", "ST", "RF"])
    assert "RF.csv" in str(exc.value) and exc.value.path == str(folder)


def test_sensor_with_different_length_or_rate(tmp_path):
    sig = known_signal(3.0)
    # a sensor that stops 0.5 s early: the others are cut to its span (ReadConfig.max_trim_s)
    res = sensor_orientations(_folder(tmp_path / "a", {"SA": sig, "ST": known_signal(2.5)}), ["SA", "ST"])
    assert res.provenance["SA"]["trimmed_samples"] == {"start": 0, "end": round(0.5 * FS)}
    # 1.5 s is more than a device's stop jitter: refused, naming the sensor
    folder = _folder(tmp_path / "b", {"SA": sig, "ST": known_signal(1.5)})
    with pytest.raises(ValidationError) as exc:
        sensor_orientations(folder, ["SA", "ST"])
    # the short recording is named (issue 14.7), with the one it falls short of
    assert "do not cover the same time span" in str(exc.value) and exc.value.path.endswith("ST.csv")
    assert "SA.csv" in str(exc.value)
    wide = sensor_orientations(folder, ["SA", "ST"], read_config=ReadConfig(max_trim_s=1.6))
    assert len(wide.time_s) == len(known_signal(1.5).time_s)
    folder2 = tmp_path / "other"
    write_physilog(folder2 / "SA.csv", sig.time_s, sig.gyr_rad_s, sig.acc_m_s2, sig.quaternions, created=CREATED)
    n = len(sig.time_s)
    t64 = np.arange(n) / 64.0
    write_physilog(folder2 / "ST.csv", t64, sig.gyr_rad_s, sig.acc_m_s2, sig.quaternions, sampling_rate_hz=64, created=CREATED)
    with pytest.raises(ValidationError) as exc:
        sensor_orientations(folder2, ["SA", "ST"])
    assert "different sampling rates" in str(exc.value) and "64 Hz" in str(exc.value)


def test_sensors_within_a_quarter_sample_keep_every_sample(tmp_path):
    """Clocks 0.2 of a sample apart either way are the same time base: nothing is cut."""
    sig = known_signal(3.0)
    early = known_signal(3.0, t0_s=sig.time_s[0] - 0.2 / FS)
    late = known_signal(3.0, t0_s=sig.time_s[0] + 0.2 / FS)
    res = sensor_orientations(_folder(tmp_path, {"SA": sig, "ST": early, "LL": late}), ["SA", "ST", "LL"])
    assert len(res.time_s) == len(sig.time_s)
    assert not any("trimmed_samples" in p for p in res.provenance.values())


def test_sensor_on_shifted_time_base(tmp_path):
    sig = known_signal(3.0)
    late = known_signal(3.0, t0_s=sig.time_s[0] + 0.4 / FS)  # clocks apart by 0.4 of a sample
    folder = _folder(tmp_path, {"SA": sig, "LL": late})
    with pytest.raises(ValidationError) as exc:
        sensor_orientations(folder, ["SA", "LL"])
    assert "same time base" in str(exc.value)


@pytest.mark.parametrize("tail", ["\n", "\n\n", ",,,,,,,\n", "\r\n \r\n", "\t\n"])
def test_empty_lines_after_the_last_sample_are_not_samples(tmp_path, signal, tail):
    """An editor's or exporter's trailing newlines (or a row of empty cells) after the data:
    the file reads as without them, and ``dataset info`` counts the same samples."""
    from biofatigue.datasets._index import sensor_file_stats

    raw = _raw(tmp_path, signal)
    clean = read_physilog(raw, "SA")
    n = len(signal.time_s)
    cut = slice(10, n - 10)
    interim = write_interim(tmp_path / "ST.csv", signal.time_s[cut], signal.gyr_rad_s[cut],
                            signal.acc_m_s2[cut], index=np.arange(cut.start, cut.stop))
    clean_interim = read_interim(interim, "ST")
    for path, ref, reader in ((raw, clean, read_physilog), (interim, clean_interim, read_interim)):
        before = sensor_file_stats(path)["n_samples"]
        with open(path, "a", newline="") as fh:
            fh.write(tail)
        got = reader(path, path.stem)
        assert got.repairs == [] and got.n_samples == ref.n_samples
        np.testing.assert_array_equal(got.data.to_numpy(), ref.data.to_numpy())
        assert sensor_file_stats(path)["n_samples"] == before


def test_a_re_saved_interim_file_reads_and_a_foreign_file_is_named(tmp_path, signal):
    """pandas re-saves the interim header as 'Unnamed: 0,timestamp,...' (or with spaces): still
    an interim file. A CSV that is neither layout says so, with both expected first lines."""
    from biofatigue.datasets import read_sensor_file
    from biofatigue.datasets._index import sensor_file_stats

    path = write_interim(tmp_path / "RF.csv", signal.time_s, signal.gyr_rad_s, signal.acc_m_s2,
                         index=np.arange(len(signal.time_s)))
    ref = read_sensor_file(path, "RF")
    for header in ("Unnamed: 0,timestamp,GyrX,GyrY,GyrZ,AccX,AccY,AccZ",
                   " , timestamp, GyrX, GyrY, GyrZ, AccX, AccY, AccZ"):
        _edit_lines(path, lambda lines, h=header: [h + "\n"] + lines[1:])
        got = read_sensor_file(path, "RF")
        assert got.source == "interim" and sensor_file_stats(path)["kind"] == "interim"
        np.testing.assert_array_equal(got.data.to_numpy(), ref.data.to_numpy())
    other = tmp_path / "LF.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ValidationError, match="neither a Physilog export nor a DUO-GAIT interim file"):
        read_sensor_file(other, "LF")
