"""The scripts in examples/ run as documented and give the results they print."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _main(name: str):
    return runpy.run_path(str(EXAMPLES / name), run_name="example")["main"]


def test_model_and_files(tmp_path):
    result = _main("model_and_files.py")(tmp_path)
    assert abs(result["total_mass_kg"] - 80.0) < 1e-9
    # 60 deg of knee flexion with 30 deg of hip flexion lowers the pelvis above the ankle
    assert 0.05 < result["height_drop_m"] < 0.25
    assert (tmp_path / "subject.osim").is_file() and (tmp_path / "knee_flexion.mot").is_file()


def test_model_and_files_as_a_script(tmp_path):
    out = subprocess.run([sys.executable, str(EXAMPLES / "model_and_files.py"), str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "total mass 80.00 kg" in out.stdout


def test_imu_to_torques(tmp_path):
    result = _main("imu_to_torques.py")(tmp_path)
    assert result["status"] == ["ok", "ok"]
    # the pipeline's accuracy goals on the DUO-GAIT sensor set (thigh-less IK)
    assert max(result["rmse_deg"].values()) < 5.0, result["rmse_deg"]
    assert result["rmse_deg"]["knee_angle_r"] < 5.0
    assert 0.6 < result["knee_ratio"] < 1.0
    assert result["n_stances"] >= 2 and result["tempo_error"] <= 1e-9
    assert np.isfinite(list(result["rmse_deg"].values())).all()


def test_fatigue_transfer(fusion_run, tmp_path):
    """The synthesis example on the tiny trained run: its step-by-step chain is the one
    ``synthesize`` runs, and it writes an OpenSim motion with its model and record."""
    from biofatigue.io import read_table

    result = _main("fatigue_transfer.py")(fusion_run, tmp_path)
    paths, rec = result["paths"], result["record"]
    for key in ("motion", "torques", "model", "record"):
        assert paths[key].is_file(), key
    syn = read_table(paths["motion"])
    assert syn.in_degrees is True and len(syn.data) == rec["frames_source"]
    assert result["n_stances"] >= 2 and result["q_f"].shape[:2] == result["t_nf"].shape[:2]
    assert max(v for c, v in result["change_deg"].items() if not c.startswith("pelvis_t")) > 0.05
    assert rec["largest_step_ratio"]["max"] <= 1.5
    assert rec["foot_skate_after_fix"]["ratio"] <= rec["foot_skate_before_fix"]["ratio"] + 1e-9
    assert set(rec["profile_scale"]) == {"sub_02"}


def test_fatigue_transfer_as_a_script(fusion_run, tmp_path):
    out = subprocess.run([sys.executable, str(EXAMPLES / "fatigue_transfer.py"), str(fusion_run), str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "wrote " in out.stdout and "foot skate" in out.stdout
    assert (tmp_path / "sub_01_with_sub_02_fatigue.mot").is_file()
