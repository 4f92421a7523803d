"""Inverse dynamics stage: analytic pendulum, external loads, filtering, validation, OpenSim's tool."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from _pendulum import (  # noqa: E402
    analytic_torque,
    external_torque,
    pendulum_model,
    swing_motion,
    write_external_loads,
)

from biofatigue.dynamics import NO_EXTERNAL_LOADS_NOTE, InverseDynamics, external_loads_info  # noqa: E402
from biofatigue.errors import ValidationError  # noqa: E402
from biofatigue.io import read_table, write_table  # noqa: E402


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_pendulum_matches_analytic_torque_unfiltered(tmp_path):
    # Through a .mot in degrees, as IK writes it: tau = I_pivot q'' + m g l sin(q) (+z positive).
    frame, q, qdd = swing_motion(degrees=True)
    mot = write_table(tmp_path / "swing.mot", frame, in_degrees=True)
    stage = InverseDynamics(lowpass_hz=None).run(mot, pendulum_model())
    tau = stage.forces_["swing_moment"].to_numpy()
    assert list(stage.forces_.columns) == ["swing_moment"]
    assert _rel_err(tau, analytic_torque(q, qdd)) < 1e-6
    out = stage.write(tmp_path / "id.sto")
    back = read_table(out)
    assert back.in_degrees is False
    assert "No external loads were applied" in back.header
    np.testing.assert_array_equal(back.data["swing_moment"].to_numpy(), tau)


def test_pendulum_with_external_force(tmp_path):
    frame, q, qdd = swing_motion()
    xml, force = write_external_loads(tmp_path, frame.index.to_numpy())
    stage = InverseDynamics(lowpass_hz=None, external_loads=xml).run(frame, pendulum_model())
    # the joint supplies what the external force does not: tau = I q'' + m g l sin q - (r x F)_z
    expected = analytic_torque(q, qdd) - external_torque(q, force)
    assert _rel_err(stage.forces_["swing_moment"].to_numpy(), expected) < 1e-6
    assert stage.metadata_["external_loads"] == "loads.xml"
    assert "No external loads" not in stage.header_


def test_lowpass_removes_jitter_before_differentiation():
    frame, q, qdd = swing_motion(duration_s=3.0, rate_hz=128.0)
    t = frame.index.to_numpy()
    noisy = frame.copy()
    noisy["swing"] = q + 0.002 * np.sin(2 * np.pi * 30.0 * t)  # 30 Hz jitter, 0.11 deg
    truth = analytic_torque(q, qdd)
    inner = slice(64, -64)
    raw = InverseDynamics(lowpass_hz=None).run(noisy, pendulum_model()).forces_["swing_moment"]
    filt = InverseDynamics().run(noisy, pendulum_model()).forces_["swing_moment"]  # 6 Hz default
    raw_err = _rel_err(raw.to_numpy()[inner], truth[inner])
    filt_err = _rel_err(filt.to_numpy()[inner], truth[inner])
    assert raw_err > 0.5  # the jitter's q'' dominates unfiltered
    assert filt_err < 0.02


def test_short_nan_gap_is_bridged_long_gap_is_an_error():
    frame, q, qdd = swing_motion(duration_s=2.0, rate_hz=100.0)
    gap = frame.copy()
    gap.iloc[50:53, 0] = np.nan
    stage = InverseDynamics(lowpass_hz=None).run(gap, pendulum_model())
    assert stage.interpolated_frames_ == [50, 51, 52]
    assert np.isfinite(stage.forces_.to_numpy()).all()
    long_gap = frame.copy()
    long_gap.iloc[50:80, 0] = np.nan
    with pytest.raises(ValidationError, match="gap of missing"):
        InverseDynamics(lowpass_hz=None).run(long_gap, pendulum_model())


@pytest.mark.parametrize("kwargs, match", [
    ({"lowpass_hz": 80.0}, "Nyquist"),
    ({"lowpass_hz": -1.0}, "lowpass_hz must be positive"),
    ({"lowpass_order": 0}, "filter order"),
])
def test_bad_parameters(kwargs, match):
    frame, _, _ = swing_motion(duration_s=1.0, rate_hz=128.0)
    with pytest.raises(ValidationError, match=match):
        InverseDynamics(**kwargs).run(frame, pendulum_model())


def test_bad_motions():
    frame, _, _ = swing_motion(duration_s=0.03, rate_hz=100.0)
    with pytest.raises(ValidationError, match="too short"):
        InverseDynamics().run(frame, pendulum_model())
    other = pd.DataFrame({"not_a_coordinate": np.zeros(20)}, index=pd.Index(np.arange(20) / 100.0, name="time"))
    with pytest.raises(ValidationError, match="no column named after a model coordinate"):
        InverseDynamics().run(other, pendulum_model())


def test_external_loads_validation(tmp_path):
    frame, _, _ = swing_motion(duration_s=2.0, rate_hz=100.0)
    t = frame.index.to_numpy()
    model = pendulum_model()
    with pytest.raises(ValidationError, match="external loads file not found") as exc:
        external_loads_info(tmp_path / "absent.xml", 0.0, 2.0)
    assert "absent.xml" in str(exc.value)
    # data covering only the first second of a two-second motion
    short_xml, _ = write_external_loads(tmp_path, t[t <= 1.0], name="short")
    with pytest.raises(ValidationError, match="do not cover") as exc:
        InverseDynamics(external_loads=short_xml).run(frame, model)
    assert "[0, 2] s" in str(exc.value) and "[0, 1] s" in str(exc.value)
    # a column the force needs is missing from the data file
    xml, _ = write_external_loads(tmp_path, t, name="cols")
    data = read_table(tmp_path / "cols.mot").data.drop(columns=["f_vy"])
    write_table(tmp_path / "cols.mot", data, in_degrees=False)
    with pytest.raises(ValidationError, match="needs columns") as exc:
        external_loads_info(xml, 0.0, 2.0, model)
    assert exc.value.column == "f_vy"
    # data file gone
    xml, _ = write_external_loads(tmp_path, t, name="gone")
    (tmp_path / "gone.mot").unlink()
    with pytest.raises(ValidationError, match="data file not found"):
        external_loads_info(xml, 0.0, 2.0, model)


def test_gait_cycle_matches_opensim_id_tool(tmp_path, reference_model_path, reference_gait_path):
    """Same motion, no filtering, both sides: our solver loop vs InverseDynamicsTool.

    The tool and we differentiate different quintic splines (its GCV spline vs our not-a-knot
    interpolant), which disagree in the first and last few frames; the interior must agree.
    The tool leaves the coupled patella coordinates at their defaults where we follow the
    coupler, which moves the patella mass: hip and pelvis columns get a looser tolerance.
    """
    from biofatigue._opensim import opensim

    osim = opensim()
    model = osim.Model(str(reference_model_path))
    model.initSystem()
    tool = osim.InverseDynamicsTool()
    tool.setModel(model)
    tool.setCoordinatesFileName(str(reference_gait_path))
    tool.setLowpassCutoffFrequency(-1)
    table = read_table(reference_gait_path)
    tool.setStartTime(float(table.data.index[0]))  # explicit range: OpenSim 4.6's default is [-inf, 2.0] s
    tool.setEndTime(float(table.data.index[-1]))
    tool.setResultsDir(str(tmp_path))
    tool.setOutputGenForceFileName("tool.sto")
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.run()
    ref = read_table(tmp_path / "tool.sto").data

    stage = InverseDynamics(lowpass_hz=None).run(reference_gait_path, reference_model_path)
    ours = stage.forces_
    assert set(ours.columns) == set(ref.columns)  # OpenSim's names, incl. knee_angle_r_beta_force
    inner = slice(12, -12)
    for col in ("knee_angle_r_moment", "knee_angle_l_moment", "ankle_angle_r_moment",
                "ankle_angle_l_moment", "lumbar_extension_moment", "arm_flex_l_moment"):
        a, b = ours[col].to_numpy()[inner], ref[col].to_numpy()[inner]
        assert np.max(np.abs(a - b)) <= 1e-3 * np.max(np.abs(ref[col])) + 1e-6, col
    for col in ("hip_flexion_r_moment", "hip_flexion_l_moment", "pelvis_ty_force", "pelvis_tilt_moment"):
        a, b = ours[col].to_numpy()[inner], ref[col].to_numpy()[inner]
        assert np.max(np.abs(a - b)) <= 1e-2 * np.max(np.abs(ref[col])), col
    # Without ground reaction forces the pelvis carries the body weight over a gait cycle.
    mass_kg = model.getTotalMass(model.getWorkingState())
    assert ours["pelvis_ty_force"].mean() == pytest.approx(mass_kg * 9.80665, rel=0.03)
    assert NO_EXTERNAL_LOADS_NOTE in stage.header_


def test_measured_base_acceleration_replaces_unobserved_translation():
    """IMU IK leaves translations at their default; the measured acceleration restores their effect."""
    from _pendulum import cart_pendulum_model, cart_torque

    frame, q, qdd = swing_motion(duration_s=2.0, rate_hz=500.0)
    t = frame.index.to_numpy()
    cart_acc = 1.5 * np.sin(2 * np.pi * 1.3 * t)
    motion = frame.assign(cart_x=0.0)  # the translation itself is not observed
    acc = pd.DataFrame({"cart_x": cart_acc}, index=frame.index)
    stage = InverseDynamics(lowpass_hz=None).run(motion, cart_pendulum_model(), accelerations=acc)
    expected = cart_torque(q, qdd, cart_acc)
    assert _rel_err(stage.forces_["swing_moment"].to_numpy(), expected) < 1e-6
    assert stage.measured_accelerations_ == ["cart_x"]
    without = InverseDynamics(lowpass_hz=None).run(motion, cart_pendulum_model())
    assert _rel_err(without.forces_["swing_moment"].to_numpy(), expected) > 0.1
    with pytest.raises(ValidationError, match="does not have"):
        InverseDynamics().run(motion, cart_pendulum_model(), accelerations=acc.rename(columns={"cart_x": "x"}))
    with pytest.raises(ValidationError, match="do not match"):
        InverseDynamics().run(motion, cart_pendulum_model(), accelerations=acc.iloc[:-3])


def test_body_origin_acceleration_from_a_mounted_imu():
    """A body spinning and translating analytically; its IMU's signals give back the origin's."""
    from scipy.spatial.transform import Rotation

    from biofatigue.consts import GRAVITY_M_S2
    from biofatigue.dynamics import body_origin_acceleration

    t = np.arange(0.0, 3.0, 1.0 / 1000.0)
    angle = 0.6 * np.sin(2 * np.pi * 0.9 * t)  # about a tilted axis
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    r_body = Rotation.from_rotvec(angle[:, None] * axis)
    w = 2 * np.pi * 0.9
    omega = (0.6 * w * np.cos(w * t))[:, None] * axis  # in ground (fixed axis)
    alpha = (-0.6 * w * w * np.sin(w * t))[:, None] * axis
    a_origin = np.column_stack([0.8 * np.cos(3 * t), 2.0 * np.sin(2 * np.pi * 1.8 * t), 0.3 * t])
    mount = Rotation.from_euler("XYZ", [10, -20, 35], degrees=True)
    p_body = np.array([-0.12, 0.05, 0.02])
    lever = r_body.apply(p_body)
    a_sensor = a_origin + np.cross(alpha, lever) + np.cross(omega, np.cross(omega, lever))
    r_sensor = r_body * mount
    g = np.array([0.0, -GRAVITY_M_S2, 0.0])
    f_sensor = r_sensor.inv().apply(a_sensor - g)
    gyro = r_sensor.inv().apply(omega)
    est = body_origin_acceleration(t, r_sensor.as_quat(scalar_first=True), f_sensor, gyro, p_body,
                                   mount.as_quat(scalar_first=True))
    inner = slice(5, -5)  # np.gradient is first order at the ends
    assert np.max(np.abs(est[inner] - a_origin[inner])) < 1e-4


def test_configured_once_model_given_to_run():
    """The constructor takes the configuration (or overrides of it); the model goes to run."""
    from biofatigue.dynamics import InverseDynamicsConfig

    frame, q, qdd = swing_motion()
    by_config = InverseDynamics(InverseDynamicsConfig(lowpass_hz=None)).run(frame, pendulum_model())
    by_override = InverseDynamics(lowpass_hz=None).run(frame, model=pendulum_model())
    assert by_config.config == by_override.config == InverseDynamicsConfig(lowpass_hz=None)
    np.testing.assert_array_equal(by_config.forces_.to_numpy(), by_override.forces_.to_numpy())
    with pytest.raises(ValidationError, match="argument of run"):
        InverseDynamics(pendulum_model())
    with pytest.raises(ValidationError, match="unknown inverse-dynamics setting"):
        InverseDynamics(low_pass=6.0)
