"""Pipeline declarations: the shipped TOML validates; bad keys, types, stages are named."""

from __future__ import annotations

import textwrap

import pytest

from biofatigue.dynamics import InverseDynamicsConfig
from biofatigue.errors import ValidationError
from biofatigue.pipeline import STAGE_ORDER, STEPS, load_pipeline

BASE = """
[pipeline]
name = "t"

[stages.orientations]
uses = "sensor_orientations"
sensors = ["SA", "RL", "LL"]

[stages.events]
uses = "foot_imu_events"

[stages.parameters]
uses = "gait_parameters"
"""


def _write(tmp_path, text: str):
    path = tmp_path / "p.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_shipped_pipeline_is_valid_and_ordered():
    spec = load_pipeline("duo_gait")
    names = [s.name for s in spec.stages]
    assert names == [n for n in STAGE_ORDER if n in names]
    assert {"orientations", "calibration", "events", "id", "parameters"} <= set(names)
    id_params = spec.stage("id").params
    assert isinstance(id_params, InverseDynamicsConfig)
    assert id_params.lowpass_hz == 6.0 and id_params.external_loads is None
    params = spec.stage("parameters").params
    assert params.outliers.min_stride_length_m == 0.2
    # every declared step exists in the registry for its stage
    assert all(STEPS[s.uses].stage == s.name for s in spec.stages)


def test_defaults_fill_absent_keys_and_hash_tracks_values(tmp_path):
    a = load_pipeline(_write(tmp_path, BASE))
    ev = a.stage("events")
    assert ev.params == STEPS["foot_imu_events"].params()
    b = load_pipeline(_write(tmp_path, BASE.replace('uses = "foot_imu_events"',
                                                    'uses = "foot_imu_events"\nlowpass_hz = 15.0')))
    assert b.stage("events").params.lowpass_hz == 15.0
    assert a.stage("events").config_hash() != b.stage("events").config_hash()
    assert a.stage("orientations").config_hash() == b.stage("orientations").config_hash()


@pytest.mark.parametrize("edit, column, expected, actual", [
    (('sensors = ["SA", "RL", "LL"]', 'sensors = ["SA", "RL", "LL"]\nsmoothing = 2'),
     "stages.orientations.smoothing", "one of", "smoothing"),
    (('uses = "foot_imu_events"', 'uses = "foot_imu_events"\nmin_stance_s = "long"'),
     "stages.events.min_stance_s", "a number", "string 'long'"),
    (('uses = "foot_imu_events"', 'uses = "foot_imu_events"\nuse_quaternions = 1'),
     "stages.events.use_quaternions", "a boolean", "integer 1"),
    (('sensors = ["SA", "RL", "LL"]', 'sensors = "SA"'),
     "stages.orientations.sensors", "a list of a string", "string 'SA'"),
    (('[stages.parameters]', '[stages.smoothing]'), "stages.smoothing", "one of", "smoothing"),
    (('uses = "gait_parameters"', 'uses = "gait_params"'), "stages.parameters.uses", "one of",
     "gait_params"),
    (('uses = "gait_parameters"', 'uses = "gait_parameters"\n[stages.parameters.outliers]\nz = 3'),
     "stages.parameters.outliers.z", "one of", "z"),
])
def test_bad_declarations_name_the_key(tmp_path, edit, column, expected, actual):
    path = _write(tmp_path, BASE.replace(*edit))
    with pytest.raises(ValidationError) as exc:
        load_pipeline(path)
    err = exc.value
    assert err.column == column
    assert expected in str(err.expected) and actual in str(err.actual)
    assert err.path == str(path) and err.line is not None  # points at the offending line
    text = path.read_text().splitlines()[err.line - 1]
    assert column.rsplit(".", 1)[-1] in text or column.split(".")[1] in text


def test_missing_prerequisite_stage_and_syntax_error(tmp_path):
    path = _write(tmp_path, BASE + '\n[stages.id]\nuses = "inverse_dynamics"\n')
    with pytest.raises(ValidationError, match="needs stage"):
        load_pipeline(path)
    path = _write(tmp_path, BASE + "\n[stages.id\n")
    with pytest.raises(ValidationError, match="not valid TOML") as exc:
        load_pipeline(path)
    assert exc.value.line is not None
    with pytest.raises(ValidationError, match="pipeline file not found"):
        load_pipeline(tmp_path / "absent.toml")


def test_stage_config_checks_values(tmp_path):
    path = _write(tmp_path, BASE.replace('sensors = ["SA", "RL", "LL"]', 'sensors = ["SA", "XX"]'))
    with pytest.raises(ValidationError, match="unknown sensor codes") as exc:
        load_pipeline(path)
    assert exc.value.path == str(path) and exc.value.column == "stages.orientations.sensors"


@pytest.mark.parametrize("key, value, match", [
    ("drift_reference", '"previous"', "unknown drift reference"),
    ("heading_method", '"north"', "unknown heading method"),
    ("static_threshold_rad_s", "-1.0", "must be positive"),
])
def test_a_value_the_stage_config_refuses_names_the_file_line_and_key(tmp_path, key, value, match):
    """The configuration class knows the field, not the file: the reader adds where it is."""
    text = BASE + f'\n[stages.calibration]\nuses = "imu_placer"\n{key} = {value}\n'
    path = _write(tmp_path, text)
    with pytest.raises(ValidationError, match=match) as exc:
        load_pipeline(path)
    err = exc.value
    assert err.path == str(path) and err.column == f"stages.calibration.{key}"
    assert path.read_text().splitlines()[err.line - 1].startswith(key)


@pytest.mark.parametrize("stage, key, value", [
    ("id", "lowpass_hz", "-6.0"),
    ("calibration", "static_threshold_rad_s", "-1.0"),
    ("events", "stance_gyr_threshold_rad_s", "-1.0"),
])
def test_out_of_range_values_are_refused_when_the_pipeline_is_read(tmp_path, stage, key, value):
    """Not after calibration and IK have run on every trial: the declaration is refused."""
    uses = {"id": "inverse_dynamics", "calibration": "imu_placer", "events": "foot_imu_events"}[stage]
    text = BASE if stage == "events" else BASE + f'\n[stages.{stage}]\nuses = "{uses}"\n'
    if stage == "id":
        text += '\n[stages.calibration]\nuses = "imu_placer"\n\n[stages.ik]\nuses = "opensense_ik"\n'
    text = text.replace(f'[stages.{stage}]\nuses = "{uses}"\n', f'[stages.{stage}]\nuses = "{uses}"\n{key} = {value}\n')
    with pytest.raises(ValidationError, match=f"{key} must be positive"):
        load_pipeline(_write(tmp_path, text))


def test_zero_switches_smoothing_and_filtering_off():
    """0 has meant 'off' for the event low-pass and the smoothing windows: still accepted."""
    from biofatigue.calibration import CalibrationConfig
    from biofatigue.events import ImuEventConfig

    ImuEventConfig(lowpass_hz=0, stance_smoothing_s=0)
    ImuEventConfig(lowpass_hz=None)
    CalibrationConfig(static_smoothing_s=0.0, zupt_smoothing_s=0.0)
    with pytest.raises(ValidationError, match="lowpass_hz must be non-negative"):
        ImuEventConfig(lowpass_hz=-1.0)
