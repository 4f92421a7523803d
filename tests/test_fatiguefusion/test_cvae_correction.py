"""The CVAE's label profile alone (``--no-cvae-correction``): exactly the profile applied to T_nf."""

from __future__ import annotations

import numpy as np
import pytest

from biofatigue.errors import ValidationError


@pytest.fixture(scope="module")
def ff_and_tnf(fusion_run):
    from biofatigue.fatiguefusion import FatigueFusion, load_source

    ff = FatigueFusion(fusion_run)
    src = load_source("sub_01/st_control", run_dir=fusion_run)
    batch = ff.encode(src)
    return ff, ff.inverse_dynamics(batch, src)


def test_profile_only_is_the_label_profile_applied_to_the_torques(ff_and_tnf):
    ff, t_nf = ff_and_tnf
    cvae = ff.models["cvae"]
    a = cvae.generate(t_nf, "sub_02", seed=1, correction=False)
    b = cvae.generate(t_nf, "sub_02", seed=2, correction=False)
    np.testing.assert_array_equal(a, b)  # z plays no part
    # the profile as the model reports it (N m for the offset kind, a ratio for the ratio kind)
    prof = cvae.fatigue_profile("sub_02").to_numpy()
    assert prof.shape == t_nf.shape[1:]
    expect = t_nf + prof[None] if cvae.net.profile_kind == "offset" else t_nf * prof[None]
    np.testing.assert_allclose(a, expect, rtol=1e-4, atol=1e-3 * np.abs(t_nf).max())
    # the full decoder adds its correction: a different output, and one that depends on z
    full = cvae.generate(t_nf, "sub_02", seed=1)
    assert np.abs(full - a).max() > 1e-4
    assert np.abs(full - cvae.generate(t_nf, "sub_02", seed=2)).max() > 0


def test_synthesis_switch_reaches_the_motion(ff_and_tnf, fusion_run):
    from biofatigue.fatiguefusion import SynthesisConfig, load_source, source_model

    ff, _ = ff_and_tnf
    src = load_source("sub_01/st_control", run_dir=fusion_run)
    model, _ = source_model(src)
    kw = dict(profiles=(("sub_02", 1.0),), tempo="source", intensity=0.0)
    full = ff.synthesize(src, SynthesisConfig(**kw, seed=0), model).motion
    only = [ff.synthesize(src, SynthesisConfig(**kw, seed=s, cvae_correction=False), model).motion for s in (0, 3)]
    # (the tiny test CVAE's correction is small: it starts at zero and trains a few epochs)
    assert np.abs(full.to_numpy() - only[0].to_numpy()).max() > 1e-5
    np.testing.assert_array_equal(only[0].to_numpy(), only[1].to_numpy())  # seed-free


def test_profile_only_needs_a_label_profile():
    import torch

    from biofatigue.learn import CVAEConfig
    from biofatigue.learn._nets import CVAE

    net = CVAE(3, 20, 2, CVAEConfig(label_profile=False, profile_knots=5))
    with pytest.raises(ValidationError, match="nothing but its correction"):
        net.generate(torch.zeros(1, 20, 3), torch.zeros(1, dtype=torch.long), correction=False)


def test_profile_change_is_carried_over_in_the_surrogates_torque_units(ff_and_tnf, fusion_run):
    """B's additive profile applied to A: the change T_f - T_nf times A's mass x height over B's
    (the surrogates' N m/(kg m)); A's own profile unscaled; a heavier source gets a larger change."""
    import dataclasses

    from biofatigue.fatiguefusion import SynthesisConfig, load_source
    from biofatigue.learn import subject_sizes

    ff, t_nf = ff_and_tnf
    if ff.models["cvae"].net.profile_kind != "offset" or not ff.data_config.torques_per_kg:
        pytest.skip("the scaling applies to an offset profile on per-kg surrogates")
    src = load_source("sub_01/st_control", run_dir=fusion_run)
    sizes = subject_sizes(fusion_run)
    (m_a, h_a), (m_b, h_b) = sizes["sub_01"], sizes["sub_02"]
    per_height = ff.data_config.torques_per_height
    expect = (m_a * (h_a if per_height else 1.0)) / (m_b * (h_b if per_height else 1.0))
    assert abs(expect - 1.0) > 0.01, "the tiny tree's subjects should differ in size"
    assert ff.profile_scale("sub_02", src) == pytest.approx(expect, rel=1e-12)
    assert ff.profile_scale("sub_01", src) == 1.0
    cfg = SynthesisConfig(profiles=(("sub_02", 1.0),), z="mean")
    raw = ff.models["cvae"].generate(t_nf, "sub_02", mean=True)
    (scaled,) = ff.fatigue_features(t_nf, cfg, src)
    np.testing.assert_allclose(scaled - t_nf, (raw - t_nf) * expect, rtol=1e-6, atol=1e-9)
    (own,) = ff.fatigue_features(t_nf, dataclasses.replace(cfg, profiles=(("sub_01", 1.0),)), src)
    np.testing.assert_array_equal(own, ff.models["cvae"].generate(t_nf, "sub_01", mean=True).astype(np.float64))
    heavy = dataclasses.replace(src, mass_kg=2.0 * src.mass_kg)
    (twice,) = ff.fatigue_features(t_nf, cfg, heavy)
    np.testing.assert_allclose(twice - t_nf, 2.0 * (scaled - t_nf), rtol=1e-6, atol=1e-9)


def test_profile_scale_names_what_is_missing(ff_and_tnf, fusion_run):
    import copy
    import dataclasses

    from biofatigue.fatiguefusion import load_source

    ff, _ = ff_and_tnf
    if ff.models["cvae"].net.profile_kind != "offset" or not ff.data_config.torques_per_kg:
        pytest.skip("the scaling applies to an offset profile on per-kg surrogates")
    src = load_source("sub_01/st_control", run_dir=fusion_run)
    with pytest.raises(ValidationError, match="source's body size is unknown"):
        ff.profile_scale("sub_02", dataclasses.replace(src, mass_kg=float("nan")))
    other = copy.copy(ff)
    other.label_sizes = {k: v for k, v in ff.label_sizes.items() if k != "sub_02"}
    with pytest.raises(ValidationError, match="lacks the profile's subject"):
        other.profile_scale("sub_02", src)
    other.label_sizes = {**ff.label_sizes, "sub_02": (float("nan"), 1.7)}
    with pytest.raises(ValidationError, match="profile subject's body size is unknown"):
        other.profile_scale("sub_02", src)
