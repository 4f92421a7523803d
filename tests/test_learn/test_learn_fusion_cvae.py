"""FusionAE fusion (weights, static/dynamic, monotonic interpolation) and CVAE conditioning."""

from __future__ import annotations

import json

import numpy as np
import pytest

from biofatigue import consts
from biofatigue.errors import ValidationError
from biofatigue.learn import linear_schedule, load_model, load_run, train_models


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny run directory with a CVAE and a FusionAE, shared by this module's tests."""
    from learn_rundir import make_run_dir, tiny_config

    run = make_run_dir(tmp_path_factory.mktemp("fusion") / "run")
    out = train_models(run, tiny_config(cvae=4, fusion_ae=15), "cvae,fusion_ae")
    return load_run(run), out


def test_fuse_weights_checked_and_monotonic_interpolation(trained):
    st, out = trained
    ae = load_model(out["fusion_ae"])
    x1, x2 = st.t[0], st.t[-1]  # sub_01 control vs sub_03 fatigue
    for bad, msg in (((0.5, 0.6), "sum to 1"), ((1.2, -0.2), ">= 0"), ((1.0,), "one fusion weight"),
                     ((0.5, np.nan), "finite")):
        with pytest.raises(ValidationError, match=msg):
            ae.fuse([x1, x2], bad)
    with pytest.raises(ValidationError, match="at least two"):
        ae.fuse([x1], [1.0])
    r1, r2 = ae.reconstruct(x1[None])[0], ae.reconstruct(x2[None])[0]
    np.testing.assert_allclose(ae.fuse([x1, x2], (1.0, 0.0)), r1, atol=1e-4)
    np.testing.assert_allclose(ae.fuse([x1, x2], (0.0, 1.0)), r2, atol=1e-4)
    # Distance measure: the root-mean-square difference (N m) between the fused output and
    # x1's reconstruction must grow monotonically as w goes 1 -> 0 (weights (w, 1 - w)), and the
    # distance to x2's reconstruction must shrink.
    ws = np.linspace(1.0, 0.0, 11)
    fused = [ae.fuse([x1, x2], (w, 1.0 - w)) for w in ws]
    d1 = np.array([np.sqrt(np.mean((f - r1) ** 2)) for f in fused])
    d2 = np.array([np.sqrt(np.mean((f - r2) ** 2)) for f in fused])
    assert (np.diff(d1) > 0).all() and (np.diff(d2) < 0).all()
    assert d1[-1] > 1.0  # the two reconstructions really differ


def test_dynamic_fusion_follows_the_schedule(trained):
    st, out = trained
    ae = load_model(out["fusion_ae"])
    a, b = st.t[:5], st.t[12:17]
    sched = linear_schedule(5)
    np.testing.assert_allclose(sched.sum(axis=1), 1.0)
    np.testing.assert_allclose(sched[[0, -1]], [[1, 0], [0, 1]])
    dyn = ae.fuse_dynamic([a, b], sched)
    assert dyn.shape == a.shape
    np.testing.assert_allclose(dyn[0], ae.reconstruct(a[:1])[0], atol=1e-4)
    np.testing.assert_allclose(dyn[-1], ae.reconstruct(b[-1:])[0], atol=1e-4)
    np.testing.assert_allclose(dyn[2], ae.fuse([a[2], b[2]], sched[2]), atol=1e-4)
    with pytest.raises(ValidationError, match="schedule"):
        ae.fuse_dynamic([a, b], sched[:4])
    with pytest.raises(ValidationError, match="sum to 1"):
        ae.fuse_dynamic([a, b], sched * 0.9)
    three = linear_schedule(5, 3)
    np.testing.assert_allclose(three[[0, 2, 4]], np.eye(3))


def test_cvae_decoder_conditioning_mechanics_and_diagnostics(trained):
    st, out = trained
    cvae = load_model(out["cvae"])
    assert cvae.subjects == ["sub_01", "sub_02", "sub_03"]
    t_nf = st.t[:2]
    g_b = cvae.generate(t_nf, "sub_02", mean=True)
    assert g_b.shape == t_nf.shape
    assert np.array_equal(g_b, cvae.generate(t_nf, 1, mean=True))  # name or index
    assert not np.allclose(g_b, cvae.generate(t_nf, "sub_03", mean=True))  # the label matters
    # z ~ N(0, I) is seeded; z = 0 is the explicit mean
    assert np.array_equal(cvae.generate(t_nf, "sub_02", seed=5), cvae.generate(t_nf, "sub_02", seed=5))
    np.testing.assert_allclose(cvae.generate(t_nf, "sub_02", z=np.zeros((2, 4))), g_b, atol=1e-6)
    with pytest.raises(ValidationError, match="subject not among"):
        cvae.generate(t_nf, "sub_99")
    m = json.loads((out["cvae"] / "metrics.json").read_text())
    assert len(m["kl_per_dim"]) == 4 and all(k >= 0 for k in m["kl_per_dim"])
    assert m["output_variance_across_z"] >= 0 and 0 <= m["conditioning_accuracy"] <= 1
    assert 0 <= m["conditioning_accuracy_own_stance"] <= 1
    assert m["conditioning_cases"] == m["n_test_pairs"] * 3  # every held-out stance x subject
    hist = m["training"]["history"]
    assert hist[0]["train_beta"] < 0.5 and hist[-1]["train_beta"] == pytest.approx(0.5)
    assert 0 <= m["baseline_own_stance_subject_mean"] <= 1
    # the learned fatigue profile of a subject, as a table a biomechanist can plot
    prof = cvae.fatigue_profile("sub_02")
    assert prof.shape == (st.t.shape[1], st.t.shape[2]) and list(prof.columns) == list(st.t_columns)
    assert prof.index[0] == 0.0 and prof.index[-1] == 100.0
    assert np.isfinite(prof.to_numpy()).all()
    if cvae.net.profile_kind == "ratio":  # ratios of torque magnitudes
        assert (prof.to_numpy() >= 0).all()
    else:  # torques added, in N m: the label's own shrunk mean fatigued-minus-control difference to start
        assert cvae.net.profile_kind == "offset"
    assert not np.allclose(prof.to_numpy(), cvae.fatigue_profile("sub_03").to_numpy())


def test_fusion_ae_linear_path_starts_as_the_pca_projection():
    """Before training, a PCA-initialised FusionAE reconstructs exactly the rank-Z projection."""
    import torch

    from biofatigue.learn._config import FusionAEConfig
    from biofatigue.learn._nets import FusionAE

    rng = np.random.default_rng(3)
    frames, channels, z = 40, 3, 5
    x = rng.normal(size=(30, frames, channels)).astype(np.float32)
    torch.manual_seed(0)
    net = FusionAE(channels, frames, FusionAEConfig(latent_dim=z, hidden=8, kernel_size=3))
    net.init_linear_path(torch.as_tensor(x))
    flat = x.reshape(len(x), -1).astype(np.float64)
    mean = flat.mean(axis=0)
    _, _, vt = np.linalg.svd(flat - mean, full_matrices=False)
    expected = ((flat - mean) @ vt[:z].T @ vt[:z] + mean).reshape(x.shape)
    with torch.no_grad():
        got = net(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-4)
    # more latent dimensions than samples: the extra components are zero, the fit is exact
    net = FusionAE(channels, frames, FusionAEConfig(latent_dim=40, hidden=8, kernel_size=3))
    net.init_linear_path(torch.as_tensor(x[:6]))
    with torch.no_grad():
        np.testing.assert_allclose(net(torch.as_tensor(x[:6])).numpy(), x[:6], atol=1e-4)
    plain = FusionAE(channels, frames, FusionAEConfig(latent_dim=z, hidden=8, kernel_size=3,
                                                      linear_path=False))
    with pytest.raises(ValidationError, match="no linear path"):
        plain.init_linear_path(torch.as_tensor(x))


def test_cvae_label_profile_init_recovers_known_fatigue_ratios():
    """T_f = F_L * T_nf (N m) with known per-label ratio profiles varying over the stance: the
    closed-form start of the decoder recovers F_L (up to its stated shrinkage towards 1) and
    reproduces T_f for the right label, not for the others."""
    import torch

    from biofatigue.learn._config import CVAEConfig
    from biofatigue.learn._nets import CVAE

    rng = np.random.default_rng(5)
    frames, channels, labels, knots = 61, 4, 3, 7
    phase = np.linspace(0.0, 1.0, knots)
    # ratios between 0.6 and 1.4, different at every knot
    profiles = 1.0 + 0.4 * np.tanh(rng.normal(size=(labels, knots, channels)))
    grid = np.linspace(0.0, 1.0, frames)
    full = np.stack([np.stack([np.interp(grid, phase, profiles[lab, :, c]) for c in range(channels)],
                              axis=1) for lab in range(labels)])  # (L, F, C)
    mean, std = np.array([5.0, -3.0, 0.5, 20.0]), np.array([10.0, 4.0, 1.0, 30.0])
    lab = np.repeat(np.arange(labels), 40)
    t_nf_phys = mean + std * (rng.normal(size=(len(lab), frames, channels)) + 1.5)
    t_f_phys = full[lab] * t_nf_phys
    norm = lambda a: ((a - mean) / std).astype(np.float32)  # noqa: E731
    torch.manual_seed(0)
    net = CVAE(channels, frames, labels, CVAEConfig(latent_dim=3, hidden=8, kernel_size=3,
                                                    profile_knots=knots, profile_kind="ratio"))
    net.set_normalization(mean, std)
    net.init_label_profile(*(torch.as_tensor(a) for a in (norm(t_nf_phys), norm(t_f_phys), lab)))
    got = net.profile.detach().numpy()
    # shrinkage towards 1 by s / (den + s) ~ 0.1 / 1.1 of (1 - F); knots average their frames
    bias = CVAE.PROFILE_SHRINKAGE / (1 + CVAE.PROFILE_SHRINKAGE) * np.abs(1 - profiles)
    assert np.all(np.abs(got - profiles) <= bias + 0.05), np.abs(got - profiles).max()
    # linear interpolation between the knots (align_corners): frame profile follows the knots
    with torch.no_grad():
        interp = net.fatigue_profile(torch.as_tensor([0])).numpy()[0]
    expected = np.stack([np.interp(grid, phase, got[0, :, c]) for c in range(channels)], axis=1)
    np.testing.assert_allclose(interp, expected, atol=1e-5)
    with torch.no_grad():
        z = torch.randn(len(lab), 3)
        x = torch.as_tensor(norm(t_nf_phys))
        out = net.decode(z, x, torch.as_tensor(lab)).numpy()
        wrong = net.decode(z, x, torch.as_tensor((lab + 1) % labels)).numpy()
    err_right = ((out - norm(t_f_phys)) ** 2).mean()
    assert ((wrong - norm(t_f_phys)) ** 2).mean() > 10 * err_right and err_right < 0.05
    # a joint without control torque (all zero): its ratio stays at 1 (no division blow-up)
    t0 = t_nf_phys.copy()
    t0[:, :, 2] = 0.0
    net.init_label_profile(*(torch.as_tensor(a) for a in (norm(t0), norm(t_f_phys), lab)))
    np.testing.assert_allclose(net.profile.detach().numpy()[:, :, 2], 1.0)
    with pytest.raises(ValidationError, match="more profile knots than frames"):
        CVAE(channels, 5, labels, CVAEConfig(latent_dim=3, hidden=8, kernel_size=3,
                                             profile_knots=knots, profile_kind="ratio")).init_label_profile(
            torch.zeros(4, 5, channels), torch.zeros(4, 5, channels), torch.zeros(4, dtype=torch.long))
    plain = CVAE(channels, frames, labels, CVAEConfig(latent_dim=3, hidden=8, kernel_size=3,
                                                      label_profile=False))
    with pytest.raises(ValidationError, match="no label fatigue profile"):
        plain.init_label_profile(*(torch.as_tensor(a) for a in (norm(t_nf_phys), norm(t_f_phys), lab)))


def test_cvae_offset_profile_init_recovers_known_fatigue_offsets():
    """T_f = T_nf + D_L (N m) with known per-label offsets varying over the stance: the closed-form
    start recovers D_L up to its stated shrinkage towards 0 and decodes T_f for the right label.
    CVAEModel.fatigue_profile reports it in N m."""
    import torch

    from biofatigue.learn._config import CVAEConfig
    from biofatigue.learn._nets import CVAE

    rng = np.random.default_rng(6)
    frames, channels, labels, knots = 61, 4, 3, 7
    phase = np.linspace(0.0, 1.0, knots)
    mean, std = np.array([5.0, -3.0, 0.5, 20.0]), np.array([10.0, 4.0, 1.0, 30.0])
    offsets = rng.normal(size=(labels, knots, channels)) * 0.5 * std  # N m
    grid = np.linspace(0.0, 1.0, frames)
    full = np.stack([np.stack([np.interp(grid, phase, offsets[lab, :, c]) for c in range(channels)],
                              axis=1) for lab in range(labels)])
    lab = np.repeat(np.arange(labels), 40)
    t_nf_phys = mean + std * rng.normal(size=(len(lab), frames, channels))
    t_f_phys = t_nf_phys + full[lab]
    norm = lambda a: ((a - mean) / std).astype(np.float32)  # noqa: E731
    torch.manual_seed(0)
    net = CVAE(channels, frames, labels, CVAEConfig(latent_dim=3, hidden=8, kernel_size=3,
                                                    profile_knots=knots, profile_kind="offset"))
    net.set_normalization(mean, std)
    net.init_label_profile(*(torch.as_tensor(a) for a in (norm(t_nf_phys), norm(t_f_phys), lab)))
    got_nm = net.profile.detach().numpy() * std  # normalised units -> N m
    np.testing.assert_allclose(got_nm / std, offsets / std / (1 + CVAE.PROFILE_SHRINKAGE), atol=1e-4)
    with torch.no_grad():
        z = torch.zeros(len(lab), 3)
        x = torch.as_tensor(norm(t_nf_phys))
        out = net.decode(z, x, torch.as_tensor(lab)).numpy()
        wrong = net.decode(z, x, torch.as_tensor((lab + 1) % labels)).numpy()
    err_right = ((out - norm(t_f_phys)) ** 2).mean()
    assert ((wrong - norm(t_f_phys)) ** 2).mean() > 10 * err_right and err_right < 0.01
    with pytest.raises(ValidationError, match="profile_kind"):
        from biofatigue.learn._config import validate
        validate(CVAEConfig(profile_kind="gain"))


def test_capacity_scaled_scales_each_stance_joint_torques_by_one_factor():
    """The FusionAE's capacity-scaled training inputs: joint torques x a per-stance, per-joint
    factor in [floor, 1] (the 3CC-lambda's RC_d within a stance), pelvis residuals unchanged."""
    from biofatigue.learn._pipeline import capacity_scaled

    cols = list(consts.DEFAULT_TORQUE_COLUMNS)
    rng = np.random.default_rng(0)
    t = rng.uniform(1.0, 2.0, size=(40, 25, len(cols)))
    out = capacity_scaled(t, cols, 0.7, seed=3)
    ratio = out / t
    joints = [k for k, c in enumerate(cols) if not c.startswith("pelvis_")]
    pelvis = [k for k, c in enumerate(cols) if c.startswith("pelvis_")]
    assert joints and pelvis
    np.testing.assert_allclose(ratio[:, :, pelvis], 1.0)
    np.testing.assert_allclose(ratio[:, :, joints], ratio[:, :1, joints].repeat(25, axis=1))  # one factor per stance
    f = ratio[:, 0, joints]
    assert f.min() >= 0.7 - 1e-12 and f.max() <= 1.0 and f.min() < 0.75 and f.max() > 0.95
    assert np.array_equal(out, capacity_scaled(t, cols, 0.7, seed=3))
    assert not np.array_equal(out, capacity_scaled(t, cols, 0.7, seed=4))
    np.testing.assert_array_equal(capacity_scaled(t, cols, 1.0, seed=3), t)


def test_fusion_ae_trained_on_capacity_scaled_torques_reconstructs_them_better(tmp_path):
    """What the chain gives the FusionAE after the 3CC-lambda (T_f+ = RC_d T_f) is reconstructed
    with a smaller error by the AE that saw such inputs in training (capacity_floor 0.5) than by
    the one trained on real torques only (capacity_floor 1.0). (What it costs on unscaled
    stances depends on the latent's size: nothing measurable at the default 256 on the demo.)"""
    import dataclasses

    from learn_rundir import make_run_dir, tiny_config

    from biofatigue.learn._pipeline import capacity_scaled

    run = make_run_dir(tmp_path / "run")
    st = load_run(run)
    cols = list(st.t_columns)
    scaled = capacity_scaled(st.t, cols, 0.5, seed=11)  # other draws than training's
    err = {}
    for floor in (1.0, 0.5):
        cfg = tiny_config(fusion_ae=10)
        cfg = dataclasses.replace(cfg, fusion_ae=dataclasses.replace(cfg.fusion_ae, capacity_floor=floor, latent_dim=24))
        out = train_models(run, cfg, "fusion_ae")["fusion_ae"]  # no restart: a changed floor retrains
        ae = load_model(out)
        err[floor] = float(np.sqrt(np.mean((ae.reconstruct(scaled) - scaled) ** 2)))
        assert json.loads((out / "config.json").read_text())["architecture"]["capacity_floor"] == floor
    assert err[0.5] < 0.5 * err[1.0], err  # measured: 1.4 vs 6.1 N m
