"""A small trained run for the synthesis, evaluation and example tests (helpers; the fixtures
``fusion_data`` and ``fusion_run`` are in ``tests/conftest.py``).

The run directory is built from a tiny generated tree's *truth*, as ``biofatigue preprocess``
would lay it out: ``ik.mot`` the true coordinates, ``id.sto`` OpenSim inverse dynamics of them
(the project's ID stage, real OpenSim), the true strides per foot, the subject's model and
``subjects.csv``. IMU calibration and IK are left out because they are not what these tests
exercise and would take minutes; the learned models are trained for real (tiny, few epochs).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd

from biofatigue.generator import CourseConfig, SynthConfig

SUBJECTS = ("sub_01", "sub_02", "sub_03")
TINY = SynthConfig(
    subjects=SUBJECTS,
    minutes_per_condition=0.2,
    visits=("st",),
    seed=11,
    course=CourseConfig(static_s=3.0, gap_s=1.0, straight_length_m=(8.0, 10.0), sit_to_stand_s=1.5,
                        sit_to_stand_cycle_s=1.5),
    write_transfer_motions=True,
)


def run_dir_from_truth(data_root: Path, run: Path) -> Path:
    """Lay out ``run`` from ``data_root/truth`` (module doc)."""
    from biofatigue.dynamics import InverseDynamics
    from biofatigue.io import read_table

    truth = data_root / "truth"
    rows = []
    for sub in SUBJECTS:
        info = json.loads((truth / sub / "subject.json").read_text(encoding="utf-8"))
        rows.append({"subject": sub, "height_cm": info["height_cm"], "mass_kg": info["mass_kg"]})
        for cond in ("control", "fatigue"):
            trial = run / sub / f"st_{cond}"
            trial.mkdir(parents=True, exist_ok=True)
            motion = truth / sub / f"st_{cond}_coordinates.mot"
            shutil.copyfile(motion, trial / "ik.mot")
            shutil.copyfile(truth / sub / "model.osim", trial / "model.osim")
            InverseDynamics().run(read_table(motion), truth / sub / "model.osim").write(trial / "id.sto")
            for foot in ("right", "left"):
                shutil.copyfile(truth / sub / f"st_{cond}_{foot}_foot_strides.csv", trial / f"strides_{foot}.csv")
    pd.DataFrame(rows).to_csv(run / "subjects.csv", index=False)
    (run / "run.json").write_text(json.dumps({"dataset_root": str(data_root)}), encoding="utf-8")
    return run


def tiny_train_config():
    """Tiny models, a few epochs each (mechanics, not accuracy)."""
    import dataclasses

    from biofatigue.learn import LearnConfig

    cfg = LearnConfig()
    small = lambda section, e: dataclasses.replace(section.train, epochs=e, batch_size=8,  # noqa: E731
                                                   early_stopping_patience=50)
    sur = dataclasses.replace(cfg.id, d_model=20, n_heads=10, n_layers=1, dim_feedforward=32, fc_hidden=32)
    return dataclasses.replace(
        cfg, threads=1,
        data=dataclasses.replace(cfg.data, test_stance_fraction=0.25),
        id=dataclasses.replace(sur, train=small(sur, 4)), fd=dataclasses.replace(sur, train=small(sur, 4)),
        cvae=dataclasses.replace(cfg.cvae, latent_dim=4, hidden=16, beta_warmup_epochs=2,
                                 train=small(cfg.cvae, 4)),
        fusion_ae=dataclasses.replace(cfg.fusion_ae, latent_dim=16, hidden=16, train=small(cfg.fusion_ae, 4)))
