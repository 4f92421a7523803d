"""biofatigue evaluate: the paper's tables on a small trained run, and the metrics themselves."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from biofatigue.cli.main import main
from biofatigue.evaluation import diversity, fid, mae, pearson_flat, pearson_per_coordinate, to_percent

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_fid_is_zero_for_one_set_and_the_squared_shift_for_a_shifted_one():
    x = np.random.default_rng(0).normal(size=(4000, 3))
    assert fid(x, x) == pytest.approx(0.0, abs=1e-4)
    shift = np.array([1.0, -2.0, 0.5])
    assert fid(x, x + shift) == pytest.approx(float(shift @ shift), rel=1e-3)
    # a wider spread: Tr(S_r + S_g - 2 sqrt(S_r S_g)) = 3 (1 + 4 - 2 * 2) for unit vs 2-sd sets
    assert fid(x, 2.0 * x) == pytest.approx(3.0, rel=0.05)


def test_diversity_pearson_mae_and_the_stance_grid():
    f = np.array([[0.0, 0.0], [3.0, 4.0]])
    assert diversity(f, n_pairs=50) == pytest.approx(5.0)
    assert diversity(np.ones((10, 2))) == 0.0
    t = np.linspace(0, 1, 300)[:, None]
    a = np.hstack([np.sin(6 * t), t])
    assert pearson_per_coordinate(a, 2 * a + 1) == pytest.approx(1.0)
    assert pearson_per_coordinate(-a, a) == pytest.approx(-1.0)
    assert pearson_flat(a, a) == pytest.approx(1.0)
    assert mae(a, a + 0.5) == pytest.approx(0.5)
    p = to_percent(a)
    assert p.shape == (101, 2) and p[0, 1] == 0.0 and p[-1, 1] == pytest.approx(1.0)
    assert p[50, 1] == pytest.approx(0.5, abs=1e-9)


@pytest.fixture(scope="module")
def evaluation(fusion_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluation") / "eval"
    rc = main(["-q", "evaluate", str(fusion_run), "--out", str(out), "--seeds", "0,1", "--max-stances", "2"])
    assert rc == 0
    return out


def test_tables_and_their_arrays(evaluation, fusion_run):
    t1 = pd.read_csv(evaluation / "table_I.csv")
    t2 = pd.read_csv(evaluation / "table_II.csv")
    assert len(t1) == 6 * 4 + 1 + 6
    assert set(t1["mode"]) >= {"paper", "residual", "residual, profile only", "hybrid"}
    assert len(t2) == 3 + 6 * 3
    assert list(t2["version"].iloc[:3]) == ["ground truth", "source stances", "reference: source stances + true fatigue effect"]
    assert list(t2["mode"].iloc[3:6]) == ["paper", "residual", "hybrid"]
    # one synthesized stance per source stance and profile subject (B = A included)
    n_src = int(t2.loc[t2["version"] == "source stances", "n_generated"].iloc[0])
    assert int(t2["n_generated"].iloc[2]) == 3 * n_src
    assert (t1["n_pairs"] == 6).all()  # 3 subjects: 6 ordered pairs
    one_seed = t1["kind"].isin(["baseline", "reference"]) | t1["mode"].isin(["residual, profile only", "hybrid"])
    assert ((t1["n_seeds"] == 2) | (one_seed & (t1["n_seeds"] == 1))).all()
    for name in ("table_I.md", "table_II.md", "summary.json", "curves_table_I.png", "progressive_synthesis.png",
                 "evaluation.run.json"):
        assert (evaluation / name).is_file(), name
    assert "Synthetic-data numbers" in (evaluation / "table_I.md").read_text()
    # every figure is recomputable from compared/: the identity baseline's MAE to GT_A and
    # B's-mean baseline's to GT_B (0: it is GT_B) from the saved arrays
    per_pair = pd.read_csv(evaluation / "table_I_per_pair.csv")
    folder = evaluation / "compared" / "table_I"
    refs = np.load(folder / "references.npz")
    assert list(refs["columns"])[:3] == ["pelvis_tilt", "pelvis_list", "pelvis_rotation"]
    for row, ref, col in (("baseline_identity", "gt_a", "mae_gt_a"), ("baseline_offset_transfer", "true_target", "mae_true")):
        d = np.load(folder / f"{row}.npz")
        assert list(d["pairs"]) == list(refs["pairs"])
        target = refs[ref] if ref in refs else d[ref]
        maes = np.abs(d["synthesized"][:, 0] - target).mean(axis=(1, 2))
        assert maes.mean() == pytest.approx(float(t1.set_index("row").loc[row, f"{col}_mean"]), rel=1e-4)
        assert len(maes) == len(per_pair[per_pair["row"] == row])
    assert float(t1.set_index("row").loc["baseline_subject_mean_B", "mae_gt_b_mean"]) < 1e-4
    # the effect MAE from the arrays: synthesized minus source against true target minus A's true
    # control; the reference row (source + true effect) has none, identity has the whole effect
    t = t1.set_index("row")
    for row in ("baseline_offset_transfer", "reference_true_effect", "baseline_identity"):
        d = np.load(folder / f"{row}.npz")
        eff = np.abs((d["synthesized"][:, 0] - d["source"]) - (d["true_target"] - refs["true_control_a"]))
        assert eff.mean(axis=(1, 2)).mean() == pytest.approx(float(t.loc[row, "mae_effect_mean"]), rel=1e-4, abs=1e-5)
    assert float(t.loc["reference_true_effect", "mae_effect_mean"]) < 1e-5
    assert float(t.loc["reference_true_effect", "effect_r_mean"]) == pytest.approx(1.0, abs=1e-5)
    true_effect = np.abs(d["true_target"] - refs["true_control_a"]).mean()
    assert float(t.loc["baseline_identity", "mae_effect_mean"]) == pytest.approx(true_effect, rel=1e-4)
    # the hybrid (kinematic weight 0.5): half the profile-only change, half B's measured
    # kinematic change, i.e. the mean of that row and the offset transfer, pair by pair
    hybrid, alone = np.load(folder / "III_hybrid.npz"), np.load(folder / "III_residual, profile only.npz")
    offset = np.load(folder / "baseline_offset_transfer.npz")
    np.testing.assert_allclose(hybrid["synthesized"], 0.5 * alone["synthesized"] + 0.5 * offset["synthesized"],
                               atol=1e-4)
    assert np.abs(hybrid["synthesized"] - alone["synthesized"]).max() > 1e-3
    # ... and the hybrid without the chain is half the identity and half the offset transfer
    identity, weighted = np.load(folder / "baseline_identity.npz"), np.load(folder / "baseline_offset_transfer_weighted.npz")
    np.testing.assert_allclose(weighted["synthesized"], 0.5 * identity["synthesized"] + 0.5 * offset["synthesized"],
                               atol=1e-4)
    # an FSF -> A row mixes in A's own measured change (not B's)
    from biofatigue.evaluation import ANGLE_COLUMNS
    from biofatigue.fatiguefusion import FatigueFusion, Q_COLUMNS

    ff = FatigueFusion(fusion_run)
    own_hybrid, own_alone = np.load(folder / "I_hybrid.npz"), np.load(folder / "I_residual, profile only.npz")
    cols = [Q_COLUMNS.index(c) for c in ANGLE_COLUMNS]
    for k, pair in enumerate(own_hybrid["pairs"]):
        a = str(pair).split("__")[0]
        kin = to_percent(ff.kinematic_profile(a, "st")[0][:, cols])
        expected = 0.5 * own_alone["synthesized"][k, 0] + 0.5 * (own_alone["source"][k] + kin)
        np.testing.assert_allclose(own_hybrid["synthesized"][k, 0], expected, atol=1e-4)
    assert "--kinematic-weight 0.5" in (evaluation / "table_I.md").read_text()
    summary = json.loads((evaluation / "summary.json").read_text())
    assert {"true_target_best_fatiguefusion_row", "table_II", "note"} <= set(summary)
    # the best row against the best baseline, pair by pair, from the per-pair table
    vs = summary["true_target_best_vs_best_baseline"]
    per = per_pair.groupby(["row", "A", "B"])["mae_true"].mean()
    diff = per.loc[summary["true_target_best_fatiguefusion_row"]] - per.loc[vs["baseline"]]
    # (the CSV holds 6 significant digits)
    assert vs["mean_difference_deg"] == pytest.approx(float(diff.mean()), abs=1e-5) and vs["n_pairs"] == 6
    assert vs["share_of_pairs_below"] == pytest.approx(float((diff < 0).mean()))
    lo, hi = vs["bootstrap_95_over_source_subjects_deg"]
    per_a = diff.groupby(level="A").mean()  # resampling whole subjects stays within their means' range
    assert per_a.min() - 1e-5 <= lo <= hi <= per_a.max() + 1e-5 and vs["n_source_subjects"] == 3


def test_evaluate_refuses_a_run_without_models(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    assert main(["evaluate", str(tmp_path / "run"), "--truth", str(tmp_path)]) == 2
    assert "trained model" in capsys.readouterr().err
