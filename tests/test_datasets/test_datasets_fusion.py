"""ahrs fusion: frame/quaternion conventions, tilt accuracy, heading drift measured and reported."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from biofatigue.consts import GRAVITY_M_S2
from biofatigue.core.rotations import tilt_from_gravity
from biofatigue.datasets import (
    FusionConfig, OrientationFusion, find_still_window, orientation_error, read_physilog,
    write_physilog,
)
from biofatigue.errors import ValidationError

from datasets_helpers import CREATED, FS, known_signal


def _frame(sig):
    import pandas as pd

    from biofatigue.consts import ACC_COLUMNS, GYR_COLUMNS
    return pd.DataFrame(np.column_stack([sig.gyr_rad_s, sig.acc_m_s2]), columns=list(GYR_COLUMNS + ACC_COLUMNS))


def test_tilt_from_gravity_points_up_with_zero_heading():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.normal(size=3)
        a[2] = abs(a[2]) + 0.2
        r = tilt_from_gravity(a * 9.8, up_axis="z")
        np.testing.assert_allclose(r.inv().apply([0, 0, 1]), a / np.linalg.norm(a), atol=1e-12)
        assert abs(r.as_euler("ZYX")[0]) < 1e-12  # heading 0
        # the same reading in a y-up frame: y up, the sensor's x axis still heads along +x
        ry = tilt_from_gravity(a * 9.8, up_axis="y")
        np.testing.assert_allclose(ry.inv().apply([0, 1, 0]), a / np.linalg.norm(a), atol=1e-12)
        x = ry.apply([1, 0, 0])
        assert abs(x[2]) < 1e-12 and x[0] > 0
    with pytest.raises(ValidationError, match="unknown up axis"):
        tilt_from_gravity(np.array([0.0, 0.0, 9.8]), up_axis="x")


# measured here (20 s): tilt RMSE madgwick 0.25, mahony 0.12, ekf 0.0002 deg; clean-gyro heading
# drift madgwick ~0.00, ekf ~0.02, mahony ~1.4 deg/min (its integral term leaks into heading)
@pytest.mark.parametrize("method, tilt_rmse_max_deg, drift_max_deg_min",
                         [("madgwick", 1.0, 0.5), ("mahony", 1.0, 3.0), ("ekf", 1.0, 0.5)])
def test_fusion_tracks_known_rotation_z_up_w_first(method, tilt_rmse_max_deg, drift_max_deg_min, record_property):
    # constant body rate about a known axis plus a smooth wobble, gravity only, tilted start
    sig = known_signal(15.0, rate_deg_s=(20.0, -10.0, 45.0), wobble_deg_s=30.0, seed=1)
    est = OrientationFusion(method, sampling_rate_hz=FS).run(_frame(sig))
    assert est.orientations_.shape == (len(sig.time_s), 4)
    assert est.still_window_found_ and est.still_window_ == (0, 64)
    err = orientation_error(est.orientations_, sig.quaternions, FS)
    figures = err.summary()
    print(f"\n{method}: {figures}")
    for k, v in figures.items():
        record_property(f"{method}_{k}", round(v, 5))
    # w-first, sensor->Earth, z up: the estimate's up axis agrees with the truth's
    assert err.tilt_rmse_deg < tilt_rmse_max_deg and err.tilt_max_deg < 2.0
    # heading starts at 0 while the truth's starts at its own yaw: the offset is that yaw
    truth_yaw = np.degrees(Rotation.from_quat(sig.quaternions[0], scalar_first=True).as_euler("ZYX")[0])
    assert err.heading_offset_deg == pytest.approx(-truth_yaw, abs=0.5)
    # clean gyroscope: heading drift stays small (measured and reported, bound per filter)
    assert abs(err.heading_drift_deg_per_min) < drift_max_deg_min
    # the conjugate (Earth->sensor) reading would be far off: the convention is not ambiguous
    conj = est.orientations_ * np.array([1, -1, -1, -1])
    assert orientation_error(conj, sig.quaternions, FS).tilt_rmse_deg > 10


def test_heading_drift_from_gyro_bias_is_measured(record_property):
    """A 0.5 deg/s bias about the (near vertical) sensor z: ~30 deg/min drift unless the bias is removed."""
    bias_deg_s = 0.5
    sig = known_signal(30.0, rate_deg_s=(0.0, 0.0, 20.0), wobble_deg_s=0.0, q_start_euler_deg=(3.0, -2.0, 0.0),
                       gyr_bias_rad_s=(0.0, 0.0, np.deg2rad(bias_deg_s)))
    tilt = np.deg2rad(np.hypot(3.0, 2.0))
    expected = bias_deg_s * 60.0 * np.cos(tilt)  # bias projected on the vertical, per minute
    raw = OrientationFusion("madgwick", sampling_rate_hz=FS, config=FusionConfig(remove_gyro_bias=False)).run(_frame(sig))
    err = orientation_error(raw.orientations_, sig.quaternions, FS)
    fixed = OrientationFusion("madgwick", sampling_rate_hz=FS).run(_frame(sig))
    err_fixed = orientation_error(fixed.orientations_, sig.quaternions, FS)
    print(f"\nmadgwick gain 0.033, 0.5 deg/s z bias, 30 s: heading drift {err.heading_drift_deg_per_min:.2f} "
          f"deg/min (gyro-only expectation {expected:.2f}), tilt RMSE {err.tilt_rmse_deg:.3f} deg; "
          f"with the still-window bias removed: {err_fixed.heading_drift_deg_per_min:.3f} deg/min, "
          f"tilt RMSE {err_fixed.tilt_rmse_deg:.3f} deg")
    record_property("bias_heading_drift_deg_per_min", round(err.heading_drift_deg_per_min, 3))
    record_property("bias_removed_heading_drift_deg_per_min", round(err_fixed.heading_drift_deg_per_min, 4))
    assert err.heading_drift_deg_per_min == pytest.approx(expected, rel=0.1)
    assert err.tilt_rmse_deg < 1.0
    np.testing.assert_allclose(fixed.gyro_bias_rad_s_, [0, 0, np.deg2rad(bias_deg_s)], atol=1e-9)
    assert abs(err_fixed.heading_drift_deg_per_min) < 0.5 and err_fixed.tilt_rmse_deg < 1.0
    assert "removed" in fixed.provenance_["gyro_bias"]


def test_still_window_later_in_the_file_runs_backward_too(tmp_path):
    # 2 s of motion, then still, then motion: the still window is found after the start
    sig = known_signal(12.0, rate_deg_s=(0.0, 0.0, 0.0), wobble_deg_s=40.0, still_s=0.0, seed=4)
    gyr = sig.gyr_rad_s.copy()
    q = sig.quaternions.copy()
    # freeze samples 256..512 (still), recompute truth for the rest from the frozen state
    gyr[256:512] = 0.0
    steps = Rotation.from_rotvec(gyr[1:] / FS)
    rots = [Rotation.from_quat(q[0], scalar_first=True)]
    for s in steps:
        rots.append(rots[-1] * s)
    truth = Rotation.concatenate(rots)
    acc = truth.inv().apply([0, 0, GRAVITY_M_S2])
    path = write_physilog(tmp_path / "LL.csv", sig.time_s, gyr, acc, truth.as_quat(scalar_first=True), created=CREATED)
    rec = read_physilog(path)
    start, stop, found = find_still_window(rec.gyr_rad_s, rec.acc_m_s2, FS)
    assert found and start == 256 and stop == 320
    est = OrientationFusion("madgwick").run(rec)
    err = orientation_error(est.orientations_, rec.quaternions, FS)
    assert err.tilt_error_deg[:256].max() < 1.5 and err.tilt_rmse_deg < 1.0
    assert est.provenance_["source"] == "ahrs" and est.provenance_["gain"] == 0.033
    assert "[256, 320) (still)" in est.provenance_["initial_orientation"]


def test_fusion_options_validated():
    sig = known_signal(3.0)
    with pytest.raises(ValidationError):
        OrientationFusion("kalman", sampling_rate_hz=FS).run(_frame(sig))
    with pytest.raises(ValidationError):
        OrientationFusion("ekf", gain=0.1, sampling_rate_hz=FS).run(_frame(sig))
    with pytest.raises(ValidationError):
        OrientationFusion("madgwick").run(_frame(sig))  # no rate
    est = OrientationFusion("mahony", gain=0.5, sampling_rate_hz=FS,
                            config=FusionConfig(mahony_ki=0.1)).run(_frame(sig))
    assert est.provenance_["k_P"] == 0.5 and est.provenance_["k_I"] == 0.1


@pytest.mark.parametrize("method, gain", [("madgwick", -1.0), ("mahony", 0.0), ("madgwick", float("nan"))])
def test_a_gain_that_is_not_positive_is_refused(method, gain):
    sig = known_signal(2.0, seed=2)
    with pytest.raises(ValidationError, match="fusion gain must be positive"):
        OrientationFusion(method, gain=gain, sampling_rate_hz=FS).run(_frame(sig))
