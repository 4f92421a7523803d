"""Event detection scored against the synthetic DUO-GAIT generator's ground truth.

One subject of the ``demo`` preset (0.5 min per condition) is generated once per session
(~30 s on 2 cores: marked slow), or taken from ``$BIOFATIGUE_SYNTH_TREE`` (a tree written by
``biofatigue dataset synth OUT --preset demo``). The truth's IC and FO are the physical contact
events of the generator's foot (its lowest point within 5 mm of the ground). Goals (straight
walking, i.e. strides that are neither turning nor gait initiation/termination in the truth):
>= 98 % of true strides detected, <= 1 % spurious ICs, turns flagged; kinematic path on the true
motion and its own model with the truth's contact height (``contact_height_m=0.005``): median
|IC error|, |FO error| and |stance error| <= 2 samples, stride length within 2 cm, clearance
within 1 cm.

The IMU detector's events are features of the foot's rotation, placed for a real foot (TRIPOD:
stance within 20 ms of the pressure plate). The generator's foot is not one at push-off: it has
no toes on the ground, so its ball leaves the ground about 20 samples before its toes-down
rotation ends (real feet: within a sample or two). Against this truth the IMU FO therefore
comes that much late (median +20 samples), and IC (the first toes-down peak after touch-down)
varies by up to 13 samples (22 in turns) about the touch-down: the generator's heel skims the
last mm above the ground for a varying time before its rotation lands it, so IMU ICs are paired
within 25 samples and FOs within 30; both are asserted as measured bands, so that a change
of either is seen.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from biofatigue.events import (
    ImuEventDetector,
    KinematicEventConfig,
    KinematicEventDetector,
    foot_points_from_motion,
)
from footsim_events import match_events

pytestmark = pytest.mark.slow
FEET = (("LF", "left"), ("RF", "right"))


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    given = os.environ.get("BIOFATIGUE_SYNTH_TREE")
    if given:
        return Path(given)
    from biofatigue.generator import generate_dataset, preset_config

    out = tmp_path_factory.mktemp("synth")
    cfg = preset_config("demo", subjects=("sub_02",), truth_torques=False,
                        write_transfer_motions=False)
    generate_dataset(out, cfg, workers=1)
    return out


def _subjects(tree: Path) -> list[str]:
    return sorted(p.name for p in (tree / "truth").iterdir() if p.name.startswith("sub_"))


def _truth(tree, sub, cond, foot):
    tr = pd.read_csv(tree / "truth" / sub / f"st_{cond}_{foot}_foot_strides.csv")
    straight = ((tr["turning_step"] == 0) & (tr["gait_initiation_or_stop"] == 0)).to_numpy()
    return tr, straight


class Score:
    def __init__(self):
        self.ic, self.fo, self.true, self.hits, self.det, self.spurious = [], [], 0, 0, 0, 0
        self.turns_true = self.turns_found = self.flag_total = self.flag_ok = 0

    def add(self, tr, straight, det, ic_col, fo_col, fs=128.0, ic_tol=10, fo_tol=10):
        ic_t, fo_t = tr[ic_col].to_numpy(), tr[fo_col].to_numpy()
        e_ic, h, _ = match_events(ic_t[straight], det.ic_samples_, tol=ic_tol)
        e_fo, _, _ = match_events(fo_t[straight], det.fo_samples_, tol=fo_tol)
        self.ic += list(e_ic)
        self.fo += list(e_fo)
        self.true += int(straight.sum())
        self.hits += h
        last = ic_t[-1] + int(round((tr["next_ic_times"].iloc[-1] - tr["ic_times"].iloc[-1]) * fs))
        # spurious: a detected IC far from every true IC (40 samples around the first and
        # last, slow gait initiation/termination steps; 20, or the pairing tolerance, elsewhere)
        true_all = np.r_[ic_t, last]
        tol = np.full(len(true_all), max(20, ic_tol))
        tol[[0, -1]] = 40
        # (detections in the walk's first and last second are not scored: the motion blends in
        # from and out to standing there, its small steps do not follow the plan's events, and
        # the truth keeps the plan's events where the foot does not leave the ground)
        blend = tr["gait_initiation_or_stop"].to_numpy().astype(bool)
        steady = true_all[:-1][~blend]
        found = det.ic_samples_[(det.ic_samples_ > steady[0] - tol[1])
                                & (det.ic_samples_ < steady[-1] + tol[1])]
        d = np.abs(found[:, None] - true_all[None, :])
        self.det += len(found)
        self.spurious += int(np.sum(~np.any(d <= tol[None, :], axis=1)))
        # turns: each true turn (a run of >= 2 turning strides) has a flagged stride inside it, and
        # flagged strides start within a true turning stride or next to one
        s = det.strides_
        flagged = s.loc[s["turning_step"], ["ic_samples", "next_ic_samples"]].to_numpy()
        turning = tr["turning_step"].to_numpy().astype(bool)
        runs = np.flatnonzero(np.diff(np.r_[0, turning.astype(int), 0]))
        for a, b in zip(runs[::2], runs[1::2]):
            if b - a < 2:   # a 180 deg turn spans >= 2 strides; single 10-deg strides are not one
                continue
            lo, hi = ic_t[a], ic_t[min(b, len(ic_t) - 1)]
            self.turns_true += 1
            found = any((f0 < hi) and (f1 > lo) for f0, f1 in flagged)
            self.turns_found += int(found)
            if not found:
                print(f"turn not flagged: true strides {a}-{b - 1} of {len(ic_t)}, samples {lo}-{hi}")
        near = turning | np.r_[turning[1:], False] | np.r_[False, turning[:-1]]
        for f0, _ in flagged:
            k = int(np.argmin(np.abs(ic_t - f0)))
            self.flag_total += 1
            self.flag_ok += int(near[k])

    def check(self, ic_max=2.0, fo_max=2.0, fo_band=None):
        """Medians of |IC error| <= ic_max and of |FO error| <= fo_max, or the median signed FO
        error inside ``fo_band`` (samples); detection, spurious ICs, turns."""
        ic, fo = np.abs(self.ic), np.abs(self.fo)
        summary = (f"IC median |err| {np.median(ic)} (mean {np.mean(self.ic):+.2f}), FO median "
                   f"|err| {np.median(fo)} (mean {np.mean(self.fo):+.2f}) samples; detected "
                   f"{self.hits}/{self.true}; spurious {self.spurious}/{self.det}; turns found "
                   f"{self.turns_found}/{self.turns_true}; flagged strides at turns "
                   f"{self.flag_ok}/{self.flag_total}")
        print(summary)
        assert np.median(ic) <= ic_max, summary
        if fo_band is None:
            assert np.median(fo) <= fo_max, summary
        else:
            assert fo_band[0] <= np.median(self.fo) <= fo_band[1], summary
        assert len(self.fo) >= 0.98 * self.true, summary
        assert self.hits >= 0.98 * self.true, summary
        assert self.spurious <= 0.01 * self.det, summary
        assert self.turns_found >= 0.9 * self.turns_true, summary
        assert self.flag_ok >= 0.9 * self.flag_total, summary


def test_imu_events_on_interim_files_vs_truth(tree):
    from biofatigue.datasets import read_sensor_file

    score = Score()
    for sub in _subjects(tree):
        for cond in ("control", "fatigue"):
            for code, foot in FEET:
                rec = read_sensor_file(tree / "interim" / f"OG_st_{cond}" / sub / f"{code}.csv", code)
                det = ImuEventDetector().run(rec.data, foot=foot, path=str(rec.path))
                assert det.orientation_source_ == "gyroscope"
                tr, straight = _truth(tree, sub, cond, foot)
                score.add(tr, straight, det, "ic_samples_in_segment", "fo_samples_in_segment",
                          ic_tol=25, fo_tol=30)
    score.check(ic_max=5.0, fo_band=(15.0, 25.0))


def test_imu_events_on_raw_file_with_quaternions_vs_truth(tree):
    from biofatigue.datasets import read_sensor_file

    score = Score()
    for sub in _subjects(tree)[:1]:
        seg = json.loads((tree / "truth" / sub / "st_segments.json").read_text())["segments"]
        for code, foot in FEET:
            rec = read_sensor_file(tree / "raw" / "OG_st_raw" / sub / f"{code}.csv", code)
            for cond in ("control", "fatigue"):
                a, b = seg[cond]["start_sample"], seg[cond]["stop_sample"]
                data = rec.data.iloc[a:b].reset_index(drop=True)
                det = ImuEventDetector().run(data, foot=foot)
                assert det.orientation_source_ == "quaternions"
                tr, straight = _truth(tree, sub, cond, foot)
                score.add(tr, straight, det, "ic_samples_in_segment", "fo_samples_in_segment",
                          ic_tol=25, fo_tol=30)
    score.check(ic_max=5.0, fo_band=(15.0, 25.0))


def _kinematic_vs_truth(model, q, tree, sub, cond, cfg, score=None, pair_within=2):
    """Per-stride errors (stance and stride time in samples, stride length in m) and the
    straight strides' stance ratios of the kinematic detector on one walk against the truth."""
    err = {"stance": [], "stride": [], "length": [], "clearance": [], "ratio": []}
    for _, foot in FEET:
        t, heel, toe = foot_points_from_motion(model, q, foot)
        det = KinematicEventDetector(cfg).run(t, heel, toe, foot)
        tr, straight = _truth(tree, sub, cond, foot)
        if score is not None:
            score.add(tr, straight, det, "ic_samples_in_segment", "fo_samples_in_segment")
        s = det.strides_.set_index("ic_samples")
        err["ratio"] += list(s.loc[~s["turning_step"], "stance_ratios"])
        for _, row in tr[straight].iterrows():
            k = int(row["ic_samples_in_segment"])
            near = s.index[np.abs(s.index - k) <= pair_within]
            if len(near):
                got = s.loc[near[0]]
                err["stance"].append(128.0 * (got["stance_times"] - row["stance_times"]))
                err["stride"].append(128.0 * (got["stride_times"] - row["stride_times"]))
                err["length"].append(got["stride_lengths"] - row["stride_lengths"])
                err["clearance"].append(got["clearances_max"] - row["clearances_max"])
    return err


def _summary(name, e):
    return (f"{name}: stance {np.median(e['stance']):+.2f} samples (|.| "
            f"{np.median(np.abs(e['stance'])):.2f}), stride time |err| "
            f"{np.median(np.abs(e['stride'])):.2f} samples, stride length |err| "
            f"{100 * np.median(np.abs(e['length'])):.2f} cm, clearance "
            f"{100 * np.median(e['clearance']):+.2f} cm, stance ratios {min(e['ratio']):.2f}-"
            f"{max(e['ratio']):.2f}, {len(e['stance'])} strides")


def test_kinematic_events_on_true_motion_vs_truth(tree):
    """The default kinematic path (speed criterion, events refined by the contact height) on the
    true motion: with its own model, and with models of another size (the motion does not fit
    them: the foot's lowest point drifts by several mm over a stance)."""
    from biofatigue.io import read_table, to_radians
    from biofatigue.model import load_model

    score = Score()
    own = {k: [] for k in ("stance", "stride", "length", "clearance", "ratio")}
    speed = {k: [] for k in own}
    other = {f: {k: [] for k in own} for f in (0.85, 1.15)}
    for sub in _subjects(tree)[:1]:
        model = load_model(tree / "truth" / sub / "model.osim")
        height = json.loads((tree / "truth" / sub / "subject.json").read_text())["height_cm"]
        models = {f: load_model(None, height_cm=f * height, mass_kg=70.0, imu_frames=False)
                  for f in other}
        for cond in ("control", "fatigue"):
            table = read_table(tree / "truth" / sub / f"st_{cond}_coordinates.mot")
            q = to_radians(table, model)
            for k, v in _kinematic_vs_truth(model, q, tree, sub, cond, KinematicEventConfig(),
                                            score).items():
                own[k] += v
            for k, v in _kinematic_vs_truth(model, q, tree, sub, cond,
                                            KinematicEventConfig(contact_height_m=None),
                                            pair_within=15).items():
                speed[k] += v
            for f, m in models.items():
                for k, v in _kinematic_vs_truth(m, to_radians(table, m), tree, sub, cond,
                                                KinematicEventConfig(), pair_within=6).items():
                    other[f][k] += v
    print(_summary("own model", own))
    print(_summary("speed criterion only", speed))
    for f, e in other.items():
        print(_summary(f"model of {f:g} x the subject's height", e))
    # own model: goals 2 samples and 2 cm; measured (sub_02 and the demo preset's other
    # subjects) stance |err| 0.3-1.0 samples, stride time 0.2-0.9, stride length 0.02-1.9 cm
    assert len(own["stance"]) >= 0.95 * score.true
    assert np.median(np.abs(own["stance"])) <= 1.0, own["stance"]
    assert abs(np.median(own["stance"])) <= 1.0, own["stance"]
    assert np.median(np.abs(own["stride"])) <= 1.0, own["stride"]
    assert np.median(np.abs(own["length"])) <= 0.01, own["length"]
    # clearance: the foot's lowest point, as the truth measures it (the detector's points sit
    # 12 mm above the sole, which the stance level removes but for the foot's pitch in swing)
    assert np.median(np.abs(own["clearance"])) <= 0.01, own["clearance"]
    score.check(ic_max=1.0, fo_max=1.0)
    # the speed criterion alone holds the stance longer: the toe's horizontal speed-up comes
    # after the ball has left the ground (measured +4 to +5 samples)
    assert 2.0 <= np.median(speed["stance"]) <= 8.0, np.median(speed["stance"])
    # another model size: the events stay near the contact events (models 15 % shorter and
    # taller than the subject under the demo preset's 16 walks: stance |err| 0.6-3.3 samples
    # per walk, the taller model's stances short by 2 samples; stride time <= 1.3 samples;
    # stance ratios 0.37-0.72)
    for f, e in other.items():
        assert len(e["stance"]) >= 0.9 * score.true, (f, len(e["stance"]))
        assert np.median(np.abs(e["stance"])) <= 3.5, (f, _summary(str(f), e))
        assert np.median(np.abs(e["stride"])) <= 1.0, (f, _summary(str(f), e))
        assert np.median(np.abs(e["length"])) <= 0.02, (f, _summary(str(f), e))
        assert 0.3 <= min(e["ratio"]) and max(e["ratio"]) <= 0.85, (f, _summary(str(f), e))
