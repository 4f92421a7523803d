"""The CVAE against true fatigue transfers: the scoring rule, and ``biofatigue models transfer``
run as a user runs it on a run directory built from a synthetic tree's truth."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from learn_rundir import tiny_config

from biofatigue.errors import ValidationError
from biofatigue.learn import DataConfig, closest_label, load_run, train_models

SUBJECTS = ("sub_01", "sub_02")


def test_closest_label_picks_the_closest_decoding():
    rng = np.random.default_rng(0)
    n, labels, frames, joints = 5, 4, 11, 3
    targets = rng.normal(size=(labels, frames, joints))
    perm = np.array([2, 0, 3, 1])
    # decoding with label l lands exactly on target perm[l] (+ small noise)
    decoded = np.stack([targets[perm] + 0.01 * rng.normal(size=targets.shape) for _ in range(n)])
    pred = closest_label(decoded, targets)
    assert pred.shape == (n, labels)
    np.testing.assert_array_equal(pred, np.broadcast_to(np.argsort(perm), (n, labels)))
    # per-stance targets (n, B, F, J) give the same answer
    np.testing.assert_array_equal(closest_label(decoded, np.broadcast_to(targets, decoded.shape)), pred)
    with pytest.raises(ValidationError, match="do not match"):
        closest_label(decoded[:, :, :5], targets)


@pytest.fixture(scope="module")
def truth_run(tmp_path_factory):
    """Two synthetic subjects and a run directory made from their true motions (ik.mot = the
    truth, id.sto = OpenSim ID of it, strides = the true ones), as another tool would write it."""
    from biofatigue.dynamics import InverseDynamics
    from biofatigue.io import read_table
    from biofatigue.generator import generate_dataset, preset_config

    base = tmp_path_factory.mktemp("transfer")
    root = base / "data"
    generate_dataset(root, preset_config("demo", subjects=SUBJECTS, minutes_per_condition=0.2, seed=3))
    truth = root / "truth"
    run = base / "run"
    for sub in SUBJECTS:
        for cond in ("control", "fatigue"):
            out = run / sub / f"st_{cond}"
            out.mkdir(parents=True)
            shutil.copyfile(truth / sub / f"st_{cond}_coordinates.mot", out / "ik.mot")
            InverseDynamics().run(read_table(out / "ik.mot"), truth / sub / "model.osim").write(out / "id.sto")
            for foot in ("left", "right"):
                shutil.copyfile(truth / sub / f"st_{cond}_{foot}_foot_strides.csv", out / f"strides_{foot}.csv")
    (run / "run.json").write_text(json.dumps({"dataset_root": str(root)}))
    return root, run


def test_models_transfer_against_the_truth(truth_run, tmp_path):
    from biofatigue.cli.main import cli

    root, run = truth_run
    train_models(run, tiny_config(cvae=2), "cvae")
    targets = tmp_path / "targets"
    res = CliRunner().invoke(cli, ["-q", "models", "transfer", str(run), "--json", "--keep-targets", str(targets)])
    assert res.exit_code == 0, res.output
    r = json.loads(res.output)
    assert r["subjects"] == list(SUBJECTS) and r["truth_root"] == str(root / "truth")
    assert r["n_control_stances"] > 0 and r["n_cases"] == 2 * r["n_control_stances"]
    assert np.sum(r["confusion_true_target_by_chosen_label"]) == r["n_cases"]
    for key in ("accuracy", "accuracy_effect", "baseline_subject_mean"):
        assert 0.0 <= r[key] <= 1.0
    assert (run / "models" / "evaluation" / "cvae_transfer.json").is_file()
    record = json.loads((run / "models" / "evaluation" / "cvae_transfer.run.json").read_text())
    assert record["config"]["command"] == "models transfer" and "torch" in record["versions"]
    assert (run / "models" / "evaluation" / "cvae_transfer.png").stat().st_size > 1000

    # The targets go through the same assembly as the run's stances: with B = A the target is
    # A's true fatigued walk, which is exactly this run's fatigue trial (and A's control, its
    # control trial); B's profile changes A's torques.
    st, tg = load_run(run, DataConfig()), load_run(targets, DataConfig())
    for a, b in (SUBJECTS, SUBJECTS[::-1]):
        for cond, key in (("fatigue", f"{a}__{a}"), ("control", f"{a}__control")):
            mine = ((st.index["subject"] == a) & (st.index["condition"] == cond)).to_numpy()
            theirs = (tg.index["subject"] == key).to_numpy()
            assert mine.sum() == theirs.sum() > 0
            np.testing.assert_allclose(tg.t[theirs], st.t[mine], atol=1e-3)
        other = tg.t[(tg.index["subject"] == f"{a}__{b}").to_numpy()].mean(axis=0)
        own = tg.t[(tg.index["subject"] == f"{a}__{a}").to_numpy()].mean(axis=0)
        assert np.abs(other - own).max() > 1.0  # N m

    # kept targets are not mixed with an earlier run's
    res = CliRunner().invoke(cli, ["models", "transfer", str(run), "--keep-targets", str(targets)])
    assert isinstance(res.exception, ValidationError) and "not empty" in str(res.exception)
    # without transfer targets: a clear error naming the missing file
    res = CliRunner().invoke(cli, ["models", "transfer", str(run), "--truth", str(tmp_path)])
    assert isinstance(res.exception, ValidationError) and "true transfer target missing" in str(res.exception)
