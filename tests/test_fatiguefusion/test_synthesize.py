"""biofatigue synthesize: the FatigueFusion chain on a small trained run, as a user runs it."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from biofatigue import consts
from biofatigue.cli.main import main
from biofatigue.io import read_table, write_table

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _files(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): _sha(p) for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def chain(fusion_run):
    """The loaded models, a source and its model (library level, for the direction tests)."""
    from biofatigue.fatiguefusion import FatigueFusion, load_source, source_model

    ff = FatigueFusion(fusion_run)
    src = load_source("sub_01/st_control", run_dir=fusion_run)
    model, _ = source_model(src)
    return ff, src, model


def _run(ff, src, model, **kw):
    from biofatigue.fatiguefusion import SynthesisConfig

    kw.setdefault("profiles", (("sub_02", 1.0),))
    kw.setdefault("z", "mean")
    kw.setdefault("tempo", "source")
    return ff.synthesize(src, SynthesisConfig(**kw), model)


def test_cli_synthesize_a_run_trial(fusion_run, tmp_path, capsys):
    out = tmp_path / "out" / "fatigued.mot"
    rc = main(["-q", "synthesize", str(fusion_run), "sub_01/st_control", "--profile", "sub_02",
               "--tempo", "source", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "synthesized motion" in printed and "foot skate" in printed
    src = read_table(fusion_run / "sub_01" / "st_control" / "ik.mot")
    syn = read_table(out)
    # the whole motion, every frame, the source's columns and units
    assert list(syn.data.columns) == list(src.data.columns)
    assert len(syn.data) == len(src.data) and syn.in_degrees is True
    np.testing.assert_allclose(syn.data.index, src.data.index, atol=1e-6)
    record = __import__("json").loads(out.with_name(out.name + ".run.json").read_text())
    cfg = record["config"]
    assert cfg["models_sha256"].keys() == {"id", "fd", "cvae", "fusion_ae"}
    assert cfg["control_variables"]["profiles"] == {"sub_02": 1.0}
    # B's profile carried over at A's size, said in the record and on the screen
    scale = cfg["profile_scale"]["sub_02"]
    assert scale > 0 and (scale == 1.0 or f"sub_02 x{scale:.2f}" in printed)
    # coordinates the models do not cover are the source's, frame for frame
    for c in cfg["coordinates_carried_over"]:
        np.testing.assert_allclose(syn.data[c].to_numpy(), src.data[c].to_numpy(), atol=1e-6)
    # the models' coordinates did change
    assert np.abs(syn.data["knee_angle_r"].to_numpy() - src.data["knee_angle_r"].to_numpy()).max() > 0.05
    # no jump at phase boundaries
    assert cfg["largest_step_ratio"]["max"] <= 1.5
    # foot skate measured before and after the fix, and the fix does not make it worse
    before, after = cfg["foot_skate_before_fix"], cfg["foot_skate_after_fix"]
    assert after["mean_speed_m_s"] <= before["mean_speed_m_s"] + 1e-9
    assert after["mean_speed_m_s"] < 0.02
    # the model's ranges (widened to what the source itself reaches) hold
    from biofatigue.fatiguefusion._assemble import coordinate_ranges_deg
    from biofatigue.model import load_model

    model = load_model(fusion_run / "sub_01" / "st_control" / "model.osim", imu_frames=False)
    for c, (lo, hi) in coordinate_ranges_deg(model, syn.data.columns).items():
        lo, hi = min(lo, src.data[c].min()), max(hi, src.data[c].max())
        v = syn.data[c].to_numpy()
        if c not in ("pelvis_tx", "pelvis_tz"):  # the root path is the skate fix's
            assert v.min() >= lo - 1e-6 and v.max() <= hi + 1e-6, c
    # torques and the subject's model beside it (the trial's own model, so the folder opens in the GUI)
    torques = read_table(out.with_name("fatigued_torques.sto"))
    assert "knee_angle_r_moment" in torques.data.columns and len(torques.data) == len(syn.data)
    from biofatigue.fatiguefusion._source import check_model_coordinates

    beside = load_model(out.with_name("fatigued_model.osim"), imu_frames=False)
    check_model_coordinates(beside, syn.data.columns, out)


def test_same_seed_same_file(fusion_run, tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"s{k}" / "x.mot"
        assert main(["-q", "synthesize", str(fusion_run), "sub_02/st_control", "--profile", "sub_03",
                     "--seed", "3", "--out", str(out)]) == 0
        outs.append(out)
    assert _sha(outs[0]) == _sha(outs[1])
    assert _sha(outs[0].with_name("x_torques.sto")) == _sha(outs[1].with_name("x_torques.sto"))


def test_foreign_mot_in_radians_with_kinematic_events(fusion_run, fusion_data, tmp_path, capsys):
    """Any OpenSim .mot: stances from the kinematic detector, accelerations differentiated,
    the project's model built at the given size and written beside the output, units kept."""
    truth = read_table(fusion_data / "truth" / "sub_03" / "st_control_coordinates.mot")
    rad = truth.data.copy()
    # an arm the models do not cover: carried over from the source, frame for frame
    rad["arm_flex_r"] = 20.0 * np.sin(2 * np.pi * rad.index.to_numpy() / 1.1)
    rot = [c for c in rad.columns if c not in consts.NOT_CONVERTED_TO_DEGREES]
    rad[rot] = np.deg2rad(rad[rot].to_numpy())
    src = tmp_path / "marker_ik.mot"
    write_table(src, rad, in_degrees=False)
    out = tmp_path / "o" / "fatigued.mot"
    rc = main(["-q", "synthesize", str(fusion_run), str(src), "--profile", "sub_01", "--out", str(out)])
    assert rc == 2 and "size" in capsys.readouterr().err  # no body size, no model: refused
    rc = main(["-q", "synthesize", str(fusion_run), str(src), "--profile", "sub_01", "--mass-kg", "70",
               "--height-cm", "175", "--tempo", "source", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    syn = read_table(out)
    assert syn.in_degrees is False and list(syn.data.columns) == list(rad.columns)
    assert out.with_name("fatigued_model.osim").is_file()
    record = __import__("json").loads(out.with_name(out.name + ".run.json").read_text())["config"]
    assert any("kinematic detector" in n for n in record["notes"])
    assert any("differentiated" in n for n in record["notes"])
    assert record["stances_used"]["right"] >= 1 and record["stances_used"]["left"] >= 1
    assert record["coordinates_carried_over"] == ["arm_flex_r"]
    np.testing.assert_allclose(syn.data["arm_flex_r"].to_numpy(), rad["arm_flex_r"].to_numpy(), atol=1e-6)
    assert record["largest_step_ratio"]["max"] <= 1.5
    # the motion moves its root for real: the root path stays the source's plus the skate fix
    shift = np.abs(syn.data["pelvis_tx"].to_numpy()[: len(rad)] - rad["pelvis_tx"].to_numpy()[: len(syn.data)])
    assert shift.max() < 0.5


def test_intensity_lowers_torques(chain):
    ff, src, model = chain
    # without the FusionAE the written torques are T_f+ itself (the AE's reconstruction error
    # of a tiny test model would blur the comparison)
    t0 = _run(ff, src, model, intensity=0.0, use_fusion_ae=False).torques
    t5 = _run(ff, src, model, intensity=0.5, use_fusion_ae=False).torques
    joints = ["hip_flexion_r_moment", "knee_angle_r_moment", "ankle_angle_r_moment", "hip_flexion_l_moment"]
    assert (t5[joints].abs().mean() < t0[joints].abs().mean()).all()
    # before the FusionAE: T_f+ = RC_d T_f, RC_d in [u, 1] = [0.5, 1] on every joint and frame
    from biofatigue.fatiguefusion import SynthesisConfig

    cfg = SynthesisConfig(profiles=(("sub_02", 1.0),), intensity=0.5, z="mean")
    out = ff.stance_chain(ff.encode(src), src, cfg)
    t_f, t_fp = out["t_f"][0], out["t_f_plus"][0]
    j = [ff.models["cvae"].shapes["columns"].index(c) for c in joints]
    ratio = np.abs(t_fp[..., j]) / np.maximum(np.abs(t_f[..., j]), 1e-9)
    assert ratio.max() <= 1.0 + 1e-6 and ratio.min() >= 0.5 - 1e-6 and ratio.min() < 0.9


def test_an_intensity_beyond_the_fusion_aes_training_is_noted(chain):
    """The FusionAE is trained on torques scaled down to its capacity_floor (0.5 by default): a
    fatigue intensity that goes further is synthesized, and the record says so."""
    ff, src, model = chain
    assert ff.ae_capacity_floor == 0.5
    far = _run(ff, src, model, intensity=0.7).record["notes"]
    assert any("beyond the torques the FusionAE was trained on" in n and "FI up to 0.5" in n for n in far), far
    for kw in ({"intensity": 0.5}, {"intensity": 0.7, "use_fusion_ae": False}, {"intensity": 0.7, "use_intensity": False}):
        from biofatigue.fatiguefusion import SynthesisConfig

        assert ff.beyond_ae_training(SynthesisConfig(profiles=(("sub_02", 1.0),), **kw)) is None, kw


def test_no_intensity_switch_and_modes_change_the_output(chain):
    ff, src, model = chain
    a = _run(ff, src, model, intensity=0.3).motion
    b = _run(ff, src, model, intensity=0.3, use_intensity=False).motion
    c = _run(ff, src, model, intensity=0.3, mode="paper").motion
    assert np.abs(a["knee_angle_r"] - b["knee_angle_r"]).max() > 1e-4
    assert np.abs(a["knee_angle_r"] - c["knee_angle_r"]).max() > 1e-2


def test_fusion_weights_one_and_zero_equal_the_single_profile(chain):
    ff, src, model = chain
    single = _run(ff, src, model).motion
    fused = _run(ff, src, model, profiles=(("sub_02", 1.0), ("sub_03", 0.0))).motion
    np.testing.assert_allclose(fused.to_numpy(), single.to_numpy(), atol=1e-5)


def test_intermediate_state_lies_between_source_and_profile(chain):
    ff, src, model = chain
    q = list(ff.models["fd"].output_columns[:-3])
    full = _run(ff, src, model).motion[q].to_numpy() - src.motion[q].to_numpy()
    half = _run(ff, src, model, profiles=(("source", 0.5), ("sub_02", 0.5))).motion[q].to_numpy() - src.motion[q].to_numpy()
    assert np.abs(half).mean() < 0.9 * np.abs(full).mean()


def test_progressive_fatigue_grows_over_the_motion(chain):
    ff, src, model = chain
    res = _run(ff, src, model, progressive=True)
    q = [c for c in ff.models["fd"].output_columns if c not in consts.PELVIS_TRANSLATIONS]
    change = np.abs(res.motion[q].to_numpy() - src.motion[q].to_numpy()).mean(axis=1)
    spans = sorted(res.batch.spans)
    first = np.concatenate([np.arange(a, b) for a, b in spans[:2]])
    last = np.concatenate([np.arange(a, b) for a, b in spans[-2:]])
    assert change[first].mean() < change[last].mean()
    from biofatigue.fatiguefusion import SynthesisConfig

    w = ff.stance_weights(res.batch, src, SynthesisConfig(profiles=(("sub_02", 1.0),), progressive=True))
    order = np.argsort([a for a, _ in res.batch.spans])
    assert w.shape[1] == 2 and np.allclose(w.sum(axis=1), 1.0)
    assert np.all(np.diff(w[order, 1]) >= 0) and w[order[0], 1] < 0.1 and w[order[-1], 1] > 0.9


def test_kinematic_weight_mixes_in_the_profiles_measured_change(chain, fusion_data, tmp_path):
    """--kinematic-weight w: each stance's change is (1 - w) the chain's plus w the profile
    subject's measured kinematic fatigue change, its mean fatigued minus non-fatigued stance in
    the run (this run's IK is the generator's truth, so that change is the true one)."""
    from biofatigue.evaluation import true_stances
    from biofatigue.fatiguefusion import Q_COLUMNS, SynthesisConfig

    ff, src, model = chain
    kin, info = ff.kinematic_profile("sub_02")
    assert info["visit"] == "st" and info["stances_fatigue"] > 0 and info["stances_control"] > 0
    truth = fusion_data / "truth" / "sub_02"
    g = ff.frames_per_stance
    true = []
    for c in ("fatigue", "control"):
        # the stances as this run has them (the true contact events, not the planned ones)
        strides = pd.read_csv(truth / f"st_{c}_right_foot_strides.csv")
        path = tmp_path / f"{c}_strides.csv"
        strides.drop(columns=[k for k in strides.columns if k.startswith("plan_")]).to_csv(path, index=False)
        true.append(true_stances(truth / f"st_{c}_coordinates.mot", path, g).mean(axis=0))
    joints = [i for i, c in enumerate(Q_COLUMNS) if not c.startswith("pelvis_")]
    true_change = (true[0] - true[1])[:, joints]
    assert np.abs(true_change).mean() > 0.2  # deg: a fatigue change to recover
    np.testing.assert_allclose(kin[:, joints], true_change, atol=0.01)
    batch = ff.encode(src)

    def change(w):
        cfg = SynthesisConfig(profiles=(("sub_02", 1.0),), z="mean", tempo="source", cvae_correction=False,
                              kinematic_weight=w)
        return ff.stance_change(batch, ff.stance_chain(batch, src, cfg), cfg)

    d0, d1, dh = change(0.0), change(1.0), change(0.5)
    np.testing.assert_allclose(dh[..., joints], 0.5 * (d0 + d1)[..., joints], atol=1e-9)
    right = ~batch.mirrored
    np.testing.assert_allclose(d1[right][..., joints], np.broadcast_to(kin[:, joints], d1[right][..., joints].shape),
                               atol=1e-9)
    assert np.abs(d1 - d0)[..., joints].max() > 0.1
    # w = 1 on every stance of both feet, pelvis angles included: the synthesized stance in the
    # models' form (right-foot, heading-canonical) is the source's plus the measured change
    assert batch.mirrored.any() and right.any()
    angles = [i for i, c in enumerate(Q_COLUMNS) if c not in consts.PELVIS_TRANSLATIONS]
    np.testing.assert_allclose(ff.stance_output(batch, d1)[..., angles], (batch.q + kin[None])[..., angles],
                               atol=1e-9)
    # progressive: the source's own state (the first weight) adds no kinematic change
    cfg = SynthesisConfig(profiles=(("sub_02", 1.0),), progressive=True, kinematic_weight=0.5)
    w = ff.stance_weights(batch, src, cfg)
    np.testing.assert_allclose(ff.kinematic_change(cfg, w), w[:, 1, None, None] * kin[None], atol=1e-12)
    rec = _run(ff, src, model, kinematic_weight=0.5).record
    assert rec["control_variables"]["kinematic_weight"] == 0.5 and rec["kinematic_profiles"]["sub_02"] == info


def test_the_kinematic_change_takes_a_visit_with_both_walks(fusion_run, tmp_path):
    """A subject with a dual-task fatigued walk but no dual-task control walk: its kinematic
    change (and its tempo) come from the single-task visit, which has both; a subject with
    no visit holding both walks is a clear error."""
    from biofatigue.errors import ValidationError
    from biofatigue.fatiguefusion import FatigueFusion

    run = tmp_path / "run"
    run.mkdir()
    for item in fusion_run.iterdir():
        if item.name not in ("sub_02", "sub_03"):
            (run / item.name).symlink_to(item)
    for sub, trials in (("sub_02", {"st_control": "st_control", "st_fatigue": "st_fatigue", "dt_fatigue": "st_fatigue"}),
                        ("sub_03", {"dt_fatigue": "st_fatigue", "st_fatigue": "st_fatigue"})):
        (run / sub).mkdir()
        for name, target in trials.items():
            (run / sub / name).symlink_to(fusion_run / sub / target)
    ff = FatigueFusion(run)
    assert ff.profile_visit("sub_02") == "st" and ff._fatigue_trial("sub_02").name == "st_fatigue"
    kin, info = ff.kinematic_profile("sub_02")
    assert info["visit"] == "st"
    np.testing.assert_allclose(kin, FatigueFusion(fusion_run).kinematic_profile("sub_02", "st")[0])
    with pytest.raises(ValidationError, match="lacks a fatigued and a non-fatigued walk of one visit"):
        ff.kinematic_profile("sub_03")


def test_tempo_changes_the_timing(chain, tmp_path):
    ff, src, model = chain
    same = _run(ff, src, model, tempo="source")
    assert len(same.motion) == len(src.motion)
    strides = src.strides["right"].copy()
    # a slower tempo: stances 40 % longer than the source's
    strides["fo_samples"] = strides["ic_samples"] + np.round(1.4 * (strides["fo_samples"] - strides["ic_samples"]))
    path = tmp_path / "slow_strides.csv"
    strides.drop(columns=[c for c in ("ic_times", "fo_times") if c in strides]).to_csv(path, index=False)
    slow = _run(ff, src, model, tempo=str(path))
    assert len(slow.motion) > len(src.motion)
    assert slow.record["tempo_stance_ratio"] > 1.3
    none = _run(ff, src, model, tempo=str(path), use_tempo=False)
    assert len(none.motion) == len(src.motion)


def test_a_walk_on_the_spot_as_imu_ik_gives_it(fusion_run, fusion_data, tmp_path, capsys):
    """An IMU IK result (OpenSense's) has no pelvis translations: its stances come from the feet
    relative to the pelvis, and the output's root path is rebuilt from the planted feet."""
    import json

    truth = fusion_data / "truth" / "sub_01"
    data = read_table(truth / "st_control_coordinates.mot").data.copy()
    for c in consts.PELVIS_TRANSLATIONS:
        data[c] = data[c].iloc[0]
    src = tmp_path / "on_the_spot.mot"
    write_table(src, data, in_degrees=True)
    out = tmp_path / "o" / "fatigued.mot"
    rc = main(["synthesize", str(fusion_run), str(src), "--profile", "sub_02", "--model", str(truth / "model.osim"),
               "--tempo", "source", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    rec = json.loads(out.with_name(out.name + ".run.json").read_text())["config"]
    assert any("relative to the pelvis" in n for n in rec["notes"]), rec["notes"]
    assert min(rec["stances_used"].values()) >= 3
    syn = read_table(out).data
    assert len(syn) == len(data)
    assert "reconstructed from the planted feet" in rec["root"]
    assert max(np.ptp(syn["pelvis_tx"]), np.ptp(syn["pelvis_tz"])) > 3.0  # it walks again


def _standing(tmp_path: Path, truth: Path) -> Path:
    data = read_table(truth).data.iloc[:400].copy()
    for c in data.columns:
        data[c] = float(data[c].iloc[0])
    path = tmp_path / "standing.mot"
    write_table(path, data, in_degrees=True)
    return path


@pytest.mark.parametrize("case", ["unknown_profile", "weights", "intensity", "kinematic_weight", "no_stance",
                                  "model_lacks", "motion_lacks", "onto_input", "not_mot"])
def test_bad_inputs_are_one_line_errors_with_no_output(case, fusion_run, fusion_data, tmp_path, capsys):
    truth = fusion_data / "truth" / "sub_01" / "st_control_coordinates.mot"
    out = tmp_path / "out" / "x.mot"
    base = ["synthesize", str(fusion_run), "sub_01/st_control", "--out", str(out)]
    size = ["--mass-kg", "70", "--height-cm", "175"]
    args = {
        "unknown_profile": base + ["--profile", "sub_99"],
        "weights": base + ["--profile", "sub_02=0.6,sub_03=0.6"],
        "intensity": base + ["--profile", "sub_02", "--intensity", "1.5"],
        "kinematic_weight": base + ["--profile", "sub_02", "--kinematic-weight", "-0.5"],
        "no_stance": ["synthesize", str(fusion_run), str(_standing(tmp_path, truth)), "--profile", "sub_02",
                      "--out", str(out), *size],
        "onto_input": None,
        "not_mot": base[:-1] + [str(tmp_path / "out" / "x.csv"), "--profile", "sub_02"],
    }
    if case in ("model_lacks", "motion_lacks"):
        data = read_table(truth).data.copy()
        if case == "model_lacks":
            data["extra_angle"] = 0.0
        else:
            data = data.drop(columns=["knee_angle_r"])
        src = tmp_path / "odd.mot"
        write_table(src, data, in_degrees=True)
        args[case] = ["synthesize", str(fusion_run), str(src), "--profile", "sub_02", "--out", str(out), *size]
    if case == "onto_input":
        src = tmp_path / "walk.mot"
        src.write_bytes(truth.read_bytes())
        out = src
        args[case] = ["synthesize", str(fusion_run), str(src), "--profile", "sub_02", "--out", str(src), *size]
    before = _files(tmp_path)
    rc = main(args[case])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    expected = {"unknown_profile": "unknown fatigue profile", "weights": "sum to 1", "intensity": "[0, 1]",
                "kinematic_weight": "kinematic weight must lie in [0, 1]",
                "no_stance": "stance", "model_lacks": "extra_angle", "motion_lacks": "knee_angle_r",
                "onto_input": "write over", "not_mot": ".mot"}[case]
    assert expected in err
    assert _files(tmp_path) == before  # nothing created or changed


def test_a_coordinate_the_model_locks_and_the_source_holds_stays_the_sources(fusion_run, fusion_data, tmp_path,
                                                                            capsys):
    """The user's model says what is locked (the official OpenSense model locks the lumbar and
    subtalar joints, and its IK keeps them still): such a coordinate keeps the source's values,
    said in the record and on the screen; a locked one the source moves is synthesized."""
    import json

    import opensim as osim

    truth = read_table(fusion_data / "truth" / "sub_03" / "st_control_coordinates.mot")
    held = truth.data.copy()
    held["lumbar_extension"] = -4.0          # still, as an IK that kept the lock gives it
    src = tmp_path / "locked_ik.mot"
    write_table(src, held, in_degrees=True)
    model = osim.Model(str(fusion_data / "truth" / "sub_03" / "model.osim"))
    for name in ("lumbar_extension", "hip_rotation_r"):
        model.getCoordinateSet().get(name).setDefaultLocked(True)
    locked_model = tmp_path / "locked.osim"
    model.printToXML(str(locked_model))
    out = tmp_path / "o" / "fatigued.mot"
    rc = main(["synthesize", str(fusion_run), str(src), "--profile", "sub_01", "--model", str(locked_model),
               "--tempo", "source", "--out", str(out)])
    printed = capsys.readouterr()
    assert rc == 0, printed.err
    syn = read_table(out).data
    np.testing.assert_allclose(syn["lumbar_extension"].to_numpy(), -4.0, atol=1e-6)
    record = json.loads(out.with_name(out.name + ".run.json").read_text())["config"]
    assert record["model_locked_kept"] == ["lumbar_extension"]
    # (the project's model locks the subtalar joints, which this truth motion moves too)
    assert "hip_rotation_r" in record["model_locked_moving_in_source"]
    assert "lumbar_extension" not in record["model_locked_moving_in_source"]
    assert "lumbar_extension" not in record["coordinates_synthesized"]
    assert "locked in the model, kept as the source's: lumbar_extension" in printed.out
    # the locked coordinate the source moves, and the free ones, did change
    n = min(len(syn), len(held))
    for c in ("hip_rotation_r", "knee_angle_r"):
        assert np.abs(syn[c].to_numpy()[:n] - held[c].to_numpy()[:n]).max() > 0.01, c


def test_the_opensense_tutorials_real_walking_is_read_and_refused_for_its_turns(fusion_run, opensense_dir, tmp_path,
                                                                               capsys):
    """Real OpenSense data (../shared/real/opensense): biofatigue's IK of the tutorial's walking
    on the official model walks on the spot; its stances come from the feet relative to the
    pelvis, and every one of them is a turning step (the subject stands 5 s, then walks a curve),
    so the synthesis refuses it, says why and writes nothing."""
    ik = tmp_path / "ik" / "walking_ik.mot"
    rc = main(["-q", "ik", str(opensense_dir / "walking_orientations_0-10.4s.sto"), "--out", str(ik),
               "--model", str(opensense_dir / "Rajagopal2015_opensense.osim"),
               "--sensor-to-opensim=-1.5707963,0,0", "--base-imu", "torso_imu", "--base-heading-axis", "z"])
    assert rc == 0, capsys.readouterr().err
    capsys.readouterr()
    out = tmp_path / "o" / "fatigued.mot"
    rc = main(["synthesize", str(fusion_run), str(ik), "--model", str(ik.with_suffix(".osim")), "--profile", "sub_02",
               "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "every one turning or flagged" in err and "right stances in all" in err
    assert not out.parent.exists() or not any(out.parent.iterdir())
