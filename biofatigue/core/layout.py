"""The file names of a run directory and of its trial folders (``RUN_DIR/<subject>/<visit>_<condition>/``).

Every stage that writes or reads a trial folder takes the names from here: ``biofatigue
preprocess`` writes them, training, synthesis, evaluation and the report read them.
"""

from __future__ import annotations

#: The calibrated sensor orientations (OpenSense table, sensors' Earth frame).
ORIENTATIONS_FILE = "orientations.sto"
#: The orientations in OpenSim ground (after the sensor-to-OpenSim rotation and heading correction).
GROUND_ORIENTATIONS_FILE = "orientations_ground.sto"
#: The subject's scaled, calibrated model.
MODEL_FILE = "model.osim"
#: The calibration's report (static window, heading, sensor offsets).
CALIBRATION_FILE = "calibration.json"
#: Inverse kinematics: the model's coordinates over time.
IK_FILE = "ik.mot"
#: The model as the IK left it: the calibrated model with the coordinates the IK freed (a
#: pipeline's ``unlock``) unlocked, so that the OpenSim GUI plays every coordinate of ``ik.mot``
#: (it holds a locked coordinate at its default whatever the motion says).
IK_MODEL_FILE = "ik_model.osim"
#: The frames IK could not solve.
IK_FAILURES_FILE = "ik_failed_frames.csv"
#: The stride table of both feet (``biofatigue.core.strides``).
STRIDES_FILE = "strides.csv"
#: Inverse dynamics: generalized forces over time.
ID_FILE = "id.sto"
#: The generalized accelerations inverse dynamics used (filtered; rad/s^2, m/s^2): with IMU IK the
#: pelvis translations' ones come from the sacrum accelerometer, not from the motion.
ID_ACCELERATIONS_FILE = "id_accelerations.sto"
#: The trial's gait parameters.
PARAMETERS_FILE = "gait_parameters.csv"
#: The run directory's table of subjects (``subject, height_cm, mass_kg``).
SUBJECTS_FILE = "subjects.csv"


def foot_strides_file(foot: str) -> str:
    """File name of one foot's stride table (``strides_right.csv``), as the generator's truth has it.

    Parameters
    ----------
    foot
        ``"right"`` or ``"left"``.

    Returns
    -------
    str
        The file name.
    """
    return f"strides_{foot}.csv"
