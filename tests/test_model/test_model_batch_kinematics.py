"""Batched numpy FK (biofatigue.model.BatchKinematics) against OpenSim's own FK.

OpenSim computes every reference pose here: the coordinates are set in a State and
``getTransformInGround`` / ``findStationLocationInGround`` are read per frame. Models: the
project's, the official Rajagopal 2016 and OpenSense models (``../shared``, skipped when absent)
and a small model built here with joint types the Rajagopal models do not use.
"""

from __future__ import annotations

import numpy as np
import pytest

from biofatigue._opensim import opensim
from biofatigue.errors import ValidationError
from biofatigue.model import BatchKinematics, load_model

TOL_M = 1e-9
TOL_ROT = 1e-9


def _opensim_poses(model, names, q, stations):
    """(rotations, origins) per body and station positions from an OpenSim State."""
    osim = opensim()
    state = model.initSystem()
    cs = model.getCoordinateSet()
    bodies = model.getBodySet()
    rot = {bodies.get(b).getName(): np.empty((len(q), 3, 3)) for b in range(bodies.getSize())}
    org = {n: np.empty((len(q), 3)) for n in rot}
    st = np.empty((len(q), len(stations), 3))
    for k in range(len(q)):
        for i, n in enumerate(names):
            c = cs.get(n)
            c.setLocked(state, False)
            c.setValue(state, float(q[k, i]), False)
        model.realizePosition(state)
        for n in rot:
            x = bodies.get(n).getTransformInGround(state)
            r = x.R()
            rot[n][k] = [[r.get(i, j) for j in range(3)] for i in range(3)]
            p = x.p()
            org[n][k] = (p.get(0), p.get(1), p.get(2))
        for s, (b, p) in enumerate(stations):
            v = bodies.get(b).findStationLocationInGround(state, osim.Vec3(*map(float, p)))
            st[k, s] = (v.get(0), v.get(1), v.get(2))
    return rot, org, st


def _check(model, q, seed=0):
    kin = BatchKinematics.from_model(model)
    q = kin.apply_couplers(q)
    rng = np.random.default_rng(seed)
    stations = [(b, tuple(rng.normal(scale=0.2, size=3))) for b in kin.body_names]
    rot, org, st = _opensim_poses(model, kin.coordinate_names, q, stations)
    tr = kin.body_transforms(q)
    assert set(tr) - {"ground"} == set(rot)
    for b in rot:
        r, p = tr[b]
        assert r.shape == (len(q), 3, 3) and p.shape == (len(q), 3)
        assert np.max(np.abs(r - rot[b])) < TOL_ROT, b
        assert np.max(np.abs(p - org[b])) < TOL_M, b
    mine = kin.station_positions(q, stations)
    assert mine.shape == (len(q), len(stations), 3)
    assert np.max(np.abs(mine - st)) < TOL_M
    only = kin.body_rotations(q, ["calcn_r"] if "calcn_r" in rot else [kin.body_names[-1]])
    for b, r in only.items():
        assert np.max(np.abs(r - rot[b])) < TOL_ROT
    return kin


def _random_q(kin, n, seed=1):
    rng = np.random.default_rng(seed)
    lo = np.maximum(kin.range_min, -np.pi)
    hi = np.minimum(kin.range_max, np.pi)
    return lo + (hi - lo) * rng.uniform(size=(n, len(lo)))


def test_project_model_random_coordinates_match_opensim():
    model = load_model()
    kin = BatchKinematics.from_model(model)
    assert kin.coordinate_names[0] == "pelvis_tilt" and "knee_angle_r_beta" in kin.coordinate_names
    _check(model, _random_q(kin, 25))


def test_wrong_shape_is_a_validation_error():
    kin = BatchKinematics.from_model(load_model())
    with pytest.raises(ValidationError, match="wrong shape"):
        kin.body_transforms(np.zeros((3, 5)))


def test_beyond_range_values_still_match_opensim():
    """Coordinates outside their range (unclamped use) go past the tabulated grid of the knee's
    splines: those values come from OpenSim's functions directly."""
    model = load_model()
    kin = BatchKinematics.from_model(model)
    q = np.tile(kin.default_values, (4, 1))
    k = kin.coordinate_names.index("knee_angle_r")
    q[:, k] = [-1.0, -0.3, 2.5, 3.2]
    _check(model, q)


def test_official_rajagopal_model_random_and_real_coordinates(reference_model_path, reference_gait_path):
    from biofatigue.io import read_table

    osim = opensim()
    model = osim.Model(str(reference_model_path))
    kin = BatchKinematics.from_model(model)
    q = _random_q(kin, 15)
    # real walking (marker-based IK, degrees) on the coordinates both models share
    gait = read_table(reference_gait_path).data
    real = np.tile(kin.default_values, (len(gait), 1))
    for i, n in enumerate(kin.coordinate_names):
        if n in gait.columns:
            v = gait[n].to_numpy(float)
            real[:, i] = v if n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") else np.radians(v)
    assert (np.ptp(real, axis=0) > 0).sum() >= 10
    _check(model, np.vstack([q, real[:: max(1, len(real) // 20)]]))


def test_official_opensense_model_matches_opensim(opensense_dir):
    osim = opensim()
    model = osim.Model(str(opensense_dir / "Rajagopal2015_opensense.osim"))
    kin = BatchKinematics.from_model(model)
    _check(model, _random_q(kin, 15, seed=4))


def _small_model(extra=None):
    """Ground -free-> a -ball-> b -gimbal-> c -slider-> d -universal-> e -pin-> f -weld-> g
    (+ an ``extra`` joint), with random offset frames."""
    osim = opensim()
    m = osim.Model()
    prev = m.getGround()
    rng = np.random.default_rng(7)

    def vec(scale):
        return osim.Vec3(*map(float, rng.normal(scale=scale, size=3)))

    kinds = [("FreeJoint", "a"), ("BallJoint", "b"), ("GimbalJoint", "c"), ("SliderJoint", "d"),
             ("UniversalJoint", "e"), ("PinJoint", "f"), ("WeldJoint", "g")]
    if extra:
        kinds.append((extra, "h"))
    for kind, name in kinds:
        body = osim.Body(name, 1.0, osim.Vec3(0), osim.Inertia(0.1, 0.1, 0.1))
        args = [f"j_{name}", prev, vec(0.1), vec(0.5), body, vec(0.1), vec(0.5)]
        if kind == "EllipsoidJoint":
            args.append(osim.Vec3(0.1, 0.2, 0.3))
        joint = getattr(osim, kind)(*args)
        m.addBody(body)
        m.addJoint(joint)
        prev = body
    m.finalizeConnections()
    return m


def test_other_joint_types_match_opensim():
    model = _small_model()
    kin = BatchKinematics.from_model(model)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.2, 1.2, size=(10, len(kin.coordinate_names)))
    _check(model, q)


def test_unsupported_joint_is_an_error_naming_it():
    model = _small_model(extra="EllipsoidJoint")
    with pytest.raises(ValidationError, match="j_h"):
        BatchKinematics.from_model(model)


def test_partials_of_chosen_coordinates_and_known_bodies_equal_the_full_evaluation():
    """``partials`` given as coordinate indices returns exactly those columns of the full
    partials; bodies passed as ``known`` are used as given and their descendants come out the
    same as without them."""
    kin = BatchKinematics.from_model(load_model())
    q = _random_q(kin, 7, seed=3)
    names = kin.coordinate_names
    bodies = ["pelvis", "femur_r", "tibia_r", "calcn_r"]
    full = kin.body_rotations(q, bodies, partials=True)
    chosen = {names.index("hip_flexion_r"), names.index("knee_angle_r"), names.index("ankle_angle_r")}
    some = kin.body_rotations(q, bodies, partials=chosen)
    for b in bodies:
        np.testing.assert_array_equal(some[b][0], full[b][0])
        assert set(some[b][1]) <= chosen
        for ci, w in some[b][1].items():
            np.testing.assert_allclose(w, full[b][1][ci], rtol=0, atol=1e-12)
        # a chosen coordinate on the body's path has its partial (nonzero for a moving joint)
        for ci in chosen & set(full[b][1]):
            assert ci in some[b][1]
    # the pelvis and femur known: the shank and foot below them are unchanged
    known = {b: full[b][0] for b in ("pelvis", "femur_r")}
    below = kin.body_rotations(q, ["tibia_r", "calcn_r"], partials=chosen - {names.index("hip_flexion_r")},
                               known=known)
    for b in ("tibia_r", "calcn_r"):
        np.testing.assert_allclose(below[b][0], full[b][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(below[b][1][names.index("knee_angle_r")], full[b][1][names.index("knee_angle_r")],
                                   rtol=0, atol=1e-12)
        assert names.index("hip_flexion_r") not in below[b][1]
