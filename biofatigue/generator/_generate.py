"""Generate a synthetic DUO-GAIT tree with its ground truth (:func:`generate_dataset`)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import re
import time
from pathlib import Path
from typing import Any
from concurrent.futures import ProcessPoolExecutor, as_completed
import multiprocessing
import os

import numpy as np
import pandas as pd
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from biofatigue.consts import (
    DEFAULT_MOTION_COORDINATES, SENSOR_BODY, SENSOR_CODES,
    SENSOR_OPENSENSE_LABEL,
)
from biofatigue.errors import ValidationError
from biofatigue.provenance import _json_default, write_json_atomic, write_run_record, write_text_atomic
from biofatigue.generator._config import SynthConfig
from biofatigue.generator._fatigue import FatigueProfile, draw_fatigue_profile
from biofatigue.generator._recording import Motion, add_translation, build_visit_motion
from biofatigue.generator._sensors import R_EARTH_FROM_GROUND, heading_offset_deg, simulate_sensor
from biofatigue.generator._truth import TRUTH_DECIMALS, TRUTH_NOTE, smooth_translation, true_stride_table
from biofatigue.generator._subjects import SUBJECT_INFO_COLUMNS, Subject, draw_subject
from biofatigue.datasets import raw_folder, segment_folder, write_interim, write_physilog
from biofatigue.model import build_model, prepare_for_overground, write_model
from biofatigue.generator._contact import foot_skate
from biofatigue.io import OrientationTable, write_orientations, write_table
from biofatigue._opensim import opensim
from biofatigue.dynamics import InverseDynamics
from biofatigue.progress import progress
from biofatigue.generator._readme import truth_readme
from biofatigue.generator._transfer import transfer_motion, write_transfer_table

log = logging.getLogger(__name__)

# ------------------------------------------------------------------------------------ helpers
def _second_derivative(time_s: np.ndarray, x: np.ndarray) -> np.ndarray:
    return make_interp_spline(time_s, x, k=5, axis=0)(time_s, 2)


def _fmt(x: float) -> str:
    return f"{x:.6f}".rstrip("0").rstrip(".") if np.isfinite(x) else ""


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([_fmt(v) if isinstance(v, float) else v for v in r])
    write_text_atomic(path, buf.getvalue())


def _writers():
    return write_physilog, write_interim


def build_subject_model(subject: Subject):
    """The subject-scaled model with IMU frames, ``pelvis_rotation`` free for turns."""
    model = build_model(subject.height_cm, subject.mass_kg, imu_frames=True)
    prepare_for_overground(model)
    return model


# ------------------------------------------------------------------------------------ truth
def _write_strides(path: Path, df: pd.DataFrame) -> None:
    rows = []
    for rec in df.itertuples(index=False):
        rows.append([int(v) if isinstance(v, (bool, np.bool_)) else
                     (float(v) if isinstance(v, (float, np.floating)) else int(v)) for v in rec])
    _write_csv(path, list(df.columns), rows)


def _profile_doc(profile: FatigueProfile, sub: str) -> dict[str, Any]:
    return {
        "subject": sub,
        "description": ("Fatigue profile of the fatigued walks (values at full intensity I = 1); "
                        "see biofatigue.generator.FatigueProfile for every field. Intensity "
                        "I(tau) = clip((tau - onset) / (1 - onset), 0, 1) ** exponent over the "
                        "fraction tau of the fatigued walk; control walks have I = 0."),
        "profile": profile.to_dict(),
    }


# ------------------------------------------------------------------------------------ visit
def _simulate_visit(cfg: SynthConfig, subject: Subject, profile: FatigueProfile, visit: str,
                    model, state, out_root: Path) -> dict[str, Any]:
    fs = float(cfg.sampling_rate_hz)
    sub = subject.sub
    labels = [SENSOR_OPENSENSE_LABEL[c] for c in SENSOR_CODES]
    motion = build_visit_motion(cfg, subject, profile, visit)
    add_translation(motion, model, state, labels, subject.height_cm, accelerations=True)
    # smooth the translation (truth and sensors use the same one)
    d = smooth_translation(motion.translation_m, fs)
    shift = d - motion.translation_m
    motion.translation_m = d
    motion.foot_points = {s: p + shift[:, None, :] for s, p in motion.foot_points.items()}

    motion.skate = foot_skate(motion.time_s, motion.foot_points, motion.load)
    d_acc = _second_derivative(motion.time_s, d)

    heading = heading_offset_deg(cfg.seed, sub, visit)
    write_physilog, write_interim = _writers()
    sensors = {}
    raw_dir = raw_folder(out_root, visit, sub)
    for code, label in zip(SENSOR_CODES, labels):
        s = simulate_sensor(cfg.seed, sub, visit, code, label, motion.kinematics[label], fs, heading,
                            cfg.noise, d_acc)
        sensors[code] = s
        write_physilog(raw_dir / f"{code}.csv", motion.time_s, s.gyr_rad_s, s.acc_m_s2, s.quat_wxyz,
                       sampling_rate_hz=fs, created=cfg.created_on)
        for seg in motion.segments:
            sl = slice(seg.start, seg.stop)
            write_interim(segment_folder(out_root, visit, seg.name, sub) / f"{code}.csv",
                          motion.time_s[sl], s.gyr_rad_s[sl], s.acc_m_s2[sl],
                          index=np.arange(seg.start, seg.stop))
    # ---- truth

    tdir = out_root / "truth" / sub
    header = f"{TRUTH_NOTE}\nTrue coordinates of subject {sub}, visit {visit}."
    seg_infos: dict[str, Any] = {}
    for seg in motion.segments:
        sl = slice(seg.start, seg.stop)
        df = motion.coordinates_frame(degrees=True, rows=sl).round(TRUTH_DECIMALS) + 0.0  # no -0.0
        write_table(tdir / f"{visit}_{seg.name}_coordinates.mot", df[list(DEFAULT_MOTION_COORDINATES)],
                    in_degrees=True, metadata={"DataRate": f"{fs:g}"},
                    header=f"{header} Segment {seg.name}")
        info = {"start_sample": seg.start, "stop_sample": seg.stop,
                "static_stop_sample": seg.static_stop,
                "start_position_m": motion.translation_m[seg.start].tolist(),
                "start_time_s": float(motion.time_s[seg.start]),
                "stop_time_s": float(motion.time_s[seg.stop - 1]),
                "static_window_s": [float(motion.time_s[seg.start]),
                                    float(motion.time_s[seg.static_stop - 1])]}
        if seg.plan is not None:
            info["walk_start_sample"] = seg.walk_start
            info["walk_duration_s"] = seg.plan.duration_s
            info["turns"] = [{"start_time_s": a + motion.time_s[seg.walk_start],
                              "stop_time_s": b + motion.time_s[seg.walk_start],
                              "heading_before_deg": h0, "heading_change_deg": dh}
                             for a, b, h0, dh in seg.plan.turns]
            tables = {}
            for side, name in (("l", "left"), ("r", "right")):
                st = true_stride_table(motion, seg, fs, side)
                tables[side] = st
                _write_strides(tdir / f"{visit}_{seg.name}_{name}_foot_strides.csv", st)
            ok = {s: t[~t["is_outlier"]] for s, t in tables.items()}
            if any(len(t) == 0 for t in ok.values()):  # very short walks: every stride is flagged
                ok = tables
            speed = [float((t["stride_lengths"] / t["stride_times"]).mean()) for t in ok.values()]
            info["summary"] = {
                "strides": {s: int(len(t)) for s, t in tables.items()},
                "straight_walking_speed_m_s": float(np.mean(speed)),
                "stride_length_m": float(np.mean([t["stride_lengths"].mean() for t in ok.values()])),
                "stride_time_s": float(np.mean([t["stride_times"].mean() for t in ok.values()])),
                "stance_ratio": float(np.mean([t["stance_ratios"].mean() for t in ok.values()])),
                "min_clearance_m": float(min(t["clearances_min"].min() for t in ok.values())),
                "stumbles": int(seg.plan.stumble.sum()),
            }
            info["summary"] = {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                               for k, v in info["summary"].items()}
        if cfg.truth_torques and seg.name in ("control", "fatigue"):
            _truth_torques(model, motion, seg, cfg, tdir / f"{visit}_{seg.name}_torques.sto", sub, visit)
        seg_infos[seg.name] = info
    # sensors truth
    q_true = np.stack([sensors[c].quat_true_wxyz for c in SENSOR_CODES], axis=1).round(TRUTH_DECIMALS) + 0.0
    write_orientations(tdir / f"{visit}_sensor_orientations.sto",
                       OrientationTable(motion.time_s, labels, q_true,
                                        metadata={"DataRate": f"{fs:g}"},
                                        header=(f"{TRUTH_NOTE}\nTrue (noise-free) orientation of each "
                                                "sensor in its Earth frame (z up), w-first; raw "
                                                "recording time base")))
    frames = _imu_frame_positions(model, labels)
    sensor_doc = {
        "description": ("Virtual Physilog sensors. R_ES(t) = Rz(heading_offset) R_EG R_GF(t) R_FS, "
                        "R_GF: model frame <label> in OpenSim ground (y up), R_FS: mounting "
                        "misalignment (frame -> sensor), R_EG: OpenSim ground -> Earth (z up). "
                        "Gyroscope = R_GS^T omega_G + bias + noise; accelerometer = R_GS^T (a_G - g_G) "
                        "+ bias + noise; quaternion = drift * R_ES * white noise."),
        "earth_from_opensim_ground": R_EARTH_FROM_GROUND.tolist(),
        "earth_from_opensim_ground_note": "x_E = x_G, y_E = -z_G, z_E = y_G (+90 deg about x)",
        "heading_offset_deg": heading,
        "noise": cfg.noise.__dict__,
        "sensors": {c: {"label": sensors[c].label, "body": SENSOR_BODY[c],
                        "position_in_body_m": frames.get(sensors[c].label),
                        "mounting_quat_wxyz": sensors[c].mounting_quat_wxyz,
                        "mounting_rotvec_deg": np.degrees(Rotation.from_quat(
                            sensors[c].mounting_quat_wxyz, scalar_first=True).as_rotvec()),
                        "gyro_bias_rad_s": sensors[c].gyr_bias_rad_s,
                        "acc_bias_m_s2": sensors[c].acc_bias_m_s2}
                    for c in SENSOR_CODES},
    }
    write_json_atomic(tdir / f"{visit}_sensors.json", sensor_doc)
    seg_doc = {"visit": visit, "subject": sub, "sampling_rate_hz": fs,
               "raw_time_rule": "time_s = (sample index + 1) / sampling_rate_hz",
               "foot_skate": motion.skate, "segments": seg_infos}
    write_json_atomic(tdir / f"{visit}_segments.json", seg_doc)
    return seg_doc


def _imu_frame_positions(model, labels: list[str]) -> dict[str, list[float]]:
    osim = opensim()
    out = {}
    for code, label in zip(SENSOR_CODES, labels):
        path = f"/bodyset/{SENSOR_BODY[code]}/{label}"
        if model.hasComponent(path):
            pof = osim.PhysicalOffsetFrame.safeDownCast(model.getComponent(path))
            t = pof.get_translation()
            out[label] = [t.get(0), t.get(1), t.get(2)]
    return out


def _truth_torques(model, motion: Motion, seg, cfg: SynthConfig, path: Path, sub: str, visit: str) -> None:
    df = motion.coordinates_frame(degrees=False, rows=slice(seg.start, seg.stop))
    idyn = InverseDynamics(lowpass_hz=cfg.id_lowpass_hz).run(df, model, in_degrees=False)
    idyn.header_ = (f"{TRUTH_NOTE}\nTrue generalized forces of subject {sub}, visit {visit}, "
                    f"segment {seg.name}: OpenSim inverse dynamics on the true motion with the "
                    f"subject's model.\n" + idyn.header_)
    idyn.write(path)


# ------------------------------------------------------------------------------------ dataset
def _write_subject_info(path: Path, subjects: list[Subject]) -> None:
    rows = [[s.info_row()[c] for c in SUBJECT_INFO_COLUMNS] for s in subjects]
    _write_csv(path, list(SUBJECT_INFO_COLUMNS), rows)


def _generate_subject(cfg_dict: dict[str, Any], sub: str, out_root: str) -> dict[str, Any]:
    """All files of one subject (runs in a worker process; depends on seed and id only)."""
    cfg = SynthConfig.from_dict(cfg_dict)
    out = Path(out_root)
    subject = draw_subject(cfg.seed, sub)
    profile = draw_fatigue_profile(cfg.seed, sub)
    tdir = out / "truth" / sub
    model = build_subject_model(subject)
    write_model(model, tdir / "model.osim")
    state = model.initSystem()
    write_json_atomic(tdir / "subject.json", {"note": TRUTH_NOTE, **subject.to_dict()})
    write_json_atomic(tdir / "fatigue_profile.json", _profile_doc(profile, sub))
    docs = {v: _simulate_visit(cfg, subject, profile, v, model, state, out) for v in cfg.visits}
    if cfg.write_transfer_motions:
        # this subject's walks with every other subject's profile (profiles depend on seed and
        # id only, so no other worker's files are needed)

        for other in cfg.subjects:
            if other == sub:
                continue
            prof_b = draw_fatigue_profile(cfg.seed, other)
            for v in cfg.visits:
                start = docs[v]["segments"]["fatigue"]["start_position_m"]
                df, strides = transfer_motion(cfg, subject, prof_b, v, model, state, start, strides=True)
                folder = out / "truth" / "transfer" / f"{sub}__{other}"
                write_transfer_table(folder / f"{v}_fatigue_coordinates.mot", df, sub, other, v,
                                     cfg.sampling_rate_hz)
                for name, table in strides.items():
                    _write_strides(folder / f"{v}_fatigue_{name}_foot_strides.csv", table)
    return docs


def _run_jobs(fn, jobs: list[tuple], workers: int, desc: str, unit: str) -> list[Any]:
    """Run ``fn(*job)`` for every job, in ``workers`` processes (1: here), results in job order."""
    if workers <= 1 or len(jobs) <= 1:
        return [fn(*job) for job in progress(jobs, desc=desc, unit=unit)]

    results: dict[int, Any] = {}
    ctx = multiprocessing.get_context("spawn")  # OpenSim state is not fork-safe
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(fn, *job): i for i, job in enumerate(jobs)}
        with progress(total=len(jobs), desc=desc, unit=unit) as bar:
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update(1)
    return [results[i] for i in range(len(jobs))]


def _n_workers(workers: int | None, n_jobs: int) -> int:
    if workers is not None and (int(workers) != workers or workers < 1):
        raise ValidationError("workers must be a positive integer or None", column="workers",
                              actual=workers)
    n = workers if workers else (os.cpu_count() or 1)
    return max(1, min(int(n), n_jobs))


#: The list of every file the generator wrote into a tree, relative to its root (``--force``
#: removes exactly these, never a file of the user's).
GENERATED_FILES = "truth/generated_files.json"
_PARTS = ("raw", "interim", "truth")
_SENSOR_FILE = re.compile(r"^(raw/OG_(st|dt)_raw|interim/OG_(st|dt)_(control|fatigue|sit_to_stand))"
                          r"/sub_\d+/(" + "|".join(SENSOR_CODES) + r")\.csv$")


def _file_stamps(out: Path) -> dict[str, tuple[int, int, int]]:
    """``{path relative to out: (inode, mtime_ns, size)}`` of the files under raw/, interim/, truth/."""
    stamps = {}
    for part in _PARTS:
        for p in sorted((out / part).rglob("*")) if (out / part).is_dir() else ():
            if p.is_file() and not p.is_symlink():
                st = p.stat()
                stamps[p.relative_to(out).as_posix()] = (st.st_ino, st.st_mtime_ns, st.st_size)
    return stamps


def _listed_files(out: Path) -> list[str] | None:
    """The generator's list of the files it wrote in ``out`` (None: no readable list)."""
    try:
        listed = json.loads((out / GENERATED_FILES).read_text(encoding="utf-8"))["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(listed, list) or not all(isinstance(f, str) for f in listed):
        return None
    return [f for f in listed if not Path(f).is_absolute() and ".." not in Path(f).parts]


def generated_files(out: str | Path) -> list[str]:
    """The files ``--force`` removes from a synthetic tree ``out`` (relative paths).

    Those listed in ``truth/generated_files.json``; for a tree written before that list
    existed, the generator's own names only: ``raw/subject_info.csv``, the sensor files
    ``raw/OG_<visit>_raw/<sub>/<LOC>.csv`` and ``interim/OG_<visit>_<segment>/<sub>/<LOC>.csv``,
    and the files under ``truth/``. Anything else in the folder is kept.

    Parameters
    ----------
    out
        The tree's root.

    Returns
    -------
    list of str
        Existing files, relative to ``out``.
    """
    out = Path(out)
    listed = _listed_files(out)
    present = _file_stamps(out)
    if listed is not None:
        return sorted(f for f in set(listed) | {GENERATED_FILES} if f in present)
    return sorted(f for f in present if f == "raw/subject_info.csv" or _SENSOR_FILE.match(f)
                  or f.startswith("truth/"))


def _remove_generated(out: Path) -> None:
    """Remove the files the generator wrote (:func:`generated_files`) and the folders they leave
    empty; every other file stays."""
    folders = set()
    for rel in generated_files(out):
        p = out / rel
        p.unlink(missing_ok=True)
        folders.update(q for q in p.parents if q != out and out in q.parents)
    for folder in sorted(folders, key=lambda q: len(q.parts), reverse=True):
        with contextlib.suppress(OSError):  # not empty: the user's files stay, and their folder
            folder.rmdir()


def _check_output_folder(out: Path, cfg_dict: dict, overwrite: bool) -> None:
    """An output folder must be new, empty, or hold a tree of the same configuration (which is
    regenerated byte for byte); ``overwrite`` replaces another synthetic tree: the files the
    generator wrote there are removed (:func:`generated_files`), any other file is kept.
    Anything else is refused: old subjects would linger beside the new ones."""
    if out.exists() and not out.is_dir():
        raise ValidationError("output path exists and is not a folder", path=out)
    if not out.is_dir() or not any(out.iterdir()):
        return
    old_config = out / "truth" / "config.json"
    if old_config.is_file():
        try:
            same = (json.loads(old_config.read_text(encoding="utf-8"))
                    == json.loads(json.dumps(cfg_dict, default=_json_default)))
        except (OSError, ValueError):
            same = False
        if same:
            return
        if overwrite:
            _remove_generated(out)
            return
        raise ValidationError("output folder holds a synthetic tree of another configuration",
                              path=out, expected="a new or empty folder (or --force to replace that tree)",
                              actual="truth/config.json differs (e.g. seed, subjects, minutes)")
    raise ValidationError("output folder is not empty and holds no synthetic tree", path=out,
                          expected="a new or empty folder",
                          actual=", ".join(sorted(p.name for p in out.iterdir())[:5]))


def generate_dataset(out_root: str | Path, config: SynthConfig | None = None, *,
                     workers: int | None = None, overwrite: bool = False) -> Path:
    """Generate a synthetic DUO-GAIT tree (raw, interim) and its ground truth under ``out_root``.

    Parameters
    ----------
    out_root
        Output folder (created). Layout: ``raw/subject_info.csv``,
        ``raw/OG_{visit}_raw/<sub>/<LOC>.csv``, ``interim/OG_{visit}_{control,fatigue,sit_to_stand}
        /<sub>/<LOC>.csv`` and ``truth/`` (see the generated ``truth/README.md``).
    config
        :class:`SynthConfig` (default: all 16 subjects, both visits, 6 min per condition).
    overwrite
        Replace a synthetic tree of another configuration in ``out_root`` (a folder holding
        anything else is never touched). Without it such a folder is refused; a tree of the same
        configuration is regenerated either way.
    workers
        Processes generating subjects (and transfer targets) in parallel; ``None``: one per CPU
        core. The files do not depend on it.

    Returns
    -------
    pathlib.Path
        ``out_root``. Same configuration (and seed) -> byte-identical files, whatever the
        number of worker processes.
    """
    cfg = config or SynthConfig()
    cfg.validate()
    _n_workers(workers, 1)
    out = Path(out_root)
    cfg_dict = cfg.to_dict()
    _check_output_folder(out, cfg_dict, overwrite)
    listed_before = _listed_files(out) or []
    before = _file_stamps(out)
    # first, so that an interrupted run is recognised as this configuration's tree and redone
    write_json_atomic(out / "truth" / "config.json", cfg_dict)
    tic = time.perf_counter()
    subjects = [draw_subject(cfg.seed, s) for s in cfg.subjects]
    _write_subject_info(out / "raw" / "subject_info.csv", subjects)
    jobs = [(cfg_dict, s.sub, str(out)) for s in subjects]
    results = _run_jobs(_generate_subject, jobs, _n_workers(workers, len(jobs)), "synthetic subjects", "subject")
    summary = {s.sub: r for s, r in zip(subjects, results)}
    write_json_atomic(out / "truth" / "config.json", cfg_dict)
    write_text_atomic(out / "truth" / "README.md", truth_readme(cfg, summary))
    # provenance: fixed creation stamp so that the tree is byte-identical for one seed
    write_run_record(out / "truth", cfg_dict, cfg.seed, created_utc="not recorded (deterministic output)",
                     command="biofatigue dataset synth", generator="biofatigue.generator.generate_dataset",
                     wall_time_note="not recorded (deterministic output)")
    after = _file_stamps(out)
    written = {f for f, stamp in after.items() if before.get(f) != stamp}
    written |= {f for f in listed_before if f in after}
    write_json_atomic(out / GENERATED_FILES, {
        "note": "every file biofatigue dataset synth wrote in this tree; --force removes these "
                "and nothing else",
        "files": sorted(written | {GENERATED_FILES})})
    log.info("synthetic dataset in %s (%.1f s)", out, time.perf_counter() - tic)
    return out
