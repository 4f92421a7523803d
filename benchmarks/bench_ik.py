"""IMU inverse-kinematics throughput: biofatigue's IK stage (both engines) vs OpenSim's IMUInverseKinematicsTool.

Both solve the same calibrated, pre-rotated orientation file (virtual DUO-GAIT sensors on
biofatigue's Rajagopal model walking, 128 Hz) on the same calibrated model over the same explicit
time range, in the same process. The tool is run as OpenSense runs it (zero sensor rotations,
its hard-coded accuracy 1e-4 and hard constraints, writes its .mot); the stage is run with
its defaults for the same sensors, thigh-less method off (same problem), and once more with
the thigh-less method on (two virtual thigh sensors more, plus the knee fit). Printed:
frames/s of each and the stage/tool ratio; also the largest difference in the observed joint
angles between tool and stage (both are OpenSim's solver: they should agree to its accuracy).

The stage runs with both engines on the same file in the same process: ``opensim`` (OpenSim's
``InverseKinematicsSolver`` frame by frame) and ``vectorised`` (the same problem for all frames
at once with numpy, one math thread); printed: frames/s of each engine's solve and of the whole
stage (incl. the thigh-less knee fit, which both share), their ratios, each run's breakdown in
seconds (``InverseKinematics.timings_s_``: solve, thigh-less fit and its knee tables, heading
search and knee fit, the rest), and the largest and RMS differences between the engines'
observed joint angles.

With ``--vs-opensim`` it prints the per-coordinate RMS difference (deg) between the engines, and
each engine's RMSE against truth, on virtual DUO-GAIT sensors (thigh-less, default noise), the
OpenSense set with thigh sensors (default noise) and, when ``../shared`` has them, the official
Rajagopal 2016 model.

With ``--accuracy`` it prints instead the RMSE against truth (deg) of the DUO-GAIT sensor set
with the thigh-less method under clean data, the synthetic preset's default noise, harsher
noise, and default noise plus lever-arm (sensor position), shank-calibration and clock errors,
and of the full OpenSense set with thigh sensors (the figures in ``biofatigue/ik/README.md``).

Usage::

    /work/venv/bin/python benchmarks/bench_ik.py [--seconds 8] [--rate 128]
    /work/venv/bin/python benchmarks/bench_ik.py --seconds 90 --modes auto --no-tool --engines vectorised
    /work/venv/bin/python benchmarks/bench_ik.py --accuracy [--seconds 6] [--rate 128] [--engine vectorised]
    /work/venv/bin/python benchmarks/bench_ik.py --vs-opensim [--seconds 6]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

LABELS = ["pelvis_imu", "torso_imu", "tibia_r_imu", "tibia_l_imu", "calcn_r_imu", "calcn_l_imu"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="walking seconds (after 2 s standing)")
    ap.add_argument("--rate", type=float, default=128.0, help="sampling rate, Hz")
    ap.add_argument("--accuracy", action="store_true", help="print RMSE vs truth instead of speed")
    ap.add_argument("--engine", default="opensim", choices=["opensim", "vectorised"],
                    help="IK engine for --accuracy")
    ap.add_argument("--vs-opensim", action="store_true",
                    help="print the vectorised engine's RMS difference to OpenSim's solver")
    ap.add_argument("--no-tool", action="store_true", help="skip OpenSim's IMUInverseKinematicsTool")
    ap.add_argument("--modes", default="off,auto",
                    help="thigh-less modes to time the stage with (comma-separated: off, auto)")
    ap.add_argument("--engines", default="opensim,vectorised",
                    help="stage engines to run (comma-separated: opensim, vectorised); the engine "
                         "comparison needs both")
    args = ap.parse_args()
    os.environ.setdefault("BIOFATIGUE_QUIET", "1")
    if args.accuracy:
        accuracy(args.seconds, args.rate, args.engine)
        return
    if args.vs_opensim:
        vs_opensim(args.seconds, args.rate)
        return

    from biofatigue._opensim import opensim
    from biofatigue.calibration import ImuCalibration
    from biofatigue.ik import IKConfig, InverseKinematics
    from biofatigue.ik._virtual import DEFAULT_NOISE, WalkingMotion, virtual_recording
    from biofatigue.io import OrientationTable, read_table, to_radians, write_orientations
    from biofatigue.model import load_model, prepare_for_overground, write_model

    osim = opensim()
    model = load_model()
    rec = virtual_recording(model, WalkingMotion(static_s=2.0, walk_s=args.seconds), LABELS,
                            sampling_rate_hz=args.rate, earth_heading_deg=40.0, noise=DEFAULT_NOISE)
    cal = ImuCalibration().run(OrientationTable(rec.time_s, rec.labels, rec.quaternions_earth),
                                     model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    t0, t1 = float(rec.time_s[0]), float(rec.time_s[-1])
    n = len(rec.time_s)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        calibrated = osim.Model(cal.model_)
        prepare_for_overground(calibrated)  # the same model the stage solves on
        model_path = write_model(calibrated, tmp / "model.osim")
        ori_path = write_orientations(tmp / "orientations.sto", cal.orientations_)

        tool_s = tool_q = None
        if not args.no_tool:
            tool = osim.IMUInverseKinematicsTool()
            tool.set_model_file(str(model_path))
            tool.set_orientations_file(str(ori_path))
            tool.set_sensor_to_opensim_rotations(osim.Vec3(0, 0, 0))
            tool.set_time_range(0, t0)  # OpenSim 4.6 defaults to [-inf, 2 s] otherwise
            tool.set_time_range(1, t1)
            tool.set_results_directory(str(tmp / "tool"))
            tic = time.perf_counter()
            tool.run(False)
            tool_s = time.perf_counter() - tic
            mot = next((tmp / "tool").glob("ik_*.mot"))
            tool_q = to_radians(read_table(mot))

        runs = {}
        cpu = {}
        for engine in args.engines.split(","):
            for thighless in args.modes.split(","):
                tic, cpu_tic = time.perf_counter(), time.process_time()
                ik = InverseKinematics(IKConfig(engine=engine, thighless=thighless)).run(
                    cal.model_, cal.orientations_, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2,
                    static_window_s=cal.window_s_)
                runs[engine, thighless] = (ik, time.perf_counter() - tic)
                cpu[engine, thighless] = time.process_time() - cpu_tic

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f}; one math thread per solve")
    print(f"frames: {n} ({n / args.rate:.1f} s at {args.rate:g} Hz), sensors: {len(LABELS)}")
    if tool_s is not None:
        print(f"OpenSim IMUInverseKinematicsTool          : {n / tool_s:9.1f} frames/s  ({tool_s:.2f} s, incl. file I/O)")
    for thighless, name in (("off", "same sensors, thigh-less off"), ("auto", "thigh-less on (DUO-GAIT default)")):
        for engine in ("opensim", "vectorised"):  # CPU time: the figure that other jobs disturb least
            if (engine, thighless) in runs:
                print(f"IK stage, {name}, engine {engine}: {n / cpu[engine, thighless]:9.1f} frames/s of CPU "
                      f"time ({cpu[engine, thighless]:.2f} s)")
        if ("opensim", thighless) not in runs or ("vectorised", thighless) not in runs:
            if ("vectorised", thighless) in runs and getattr(runs["vectorised", thighless][0], "timings_s_", None):
                tm = runs["vectorised", thighless][0].timings_s_
                rest = tm["stage"] - tm.get("solve", 0.0) - tm.get("thighless", 0.0)
                print("  breakdown vectorised (s): " + ", ".join(f"{k} {x:.2f}" for k, x in tm.items() if k != "stage")
                      + f", rest {rest:.2f}")
            continue
        (o, o_s), (v, v_s) = runs["opensim", thighless], runs["vectorised", thighless]
        print(f"IK stage, {name}:")
        print(f"  engine opensim   : solve {o.frames_per_s_:9.1f} frames/s, whole stage {n / o_s:9.1f} frames/s ({o_s:.2f} s)")
        print(f"  engine vectorised: solve {v.frames_per_s_:9.1f} frames/s, whole stage {n / v_s:9.1f} frames/s ({v_s:.2f} s)")
        print(f"  ratio vectorised / opensim: solve {v.frames_per_s_ / o.frames_per_s_:.1f}x, whole stage {o_s / v_s:.1f}x")
        for label, r in (("opensim", o), ("vectorised", v)):
            tm = getattr(r, "timings_s_", None)
            if tm:
                rest = tm["stage"] - tm.get("solve", 0.0) - tm.get("thighless", 0.0)
                parts = ", ".join(f"{k} {x:.2f}" for k, x in tm.items() if k != "stage")
                print(f"  breakdown {label:10s} (s): {parts}, rest {rest:.2f}")
        cols = [c for c in o.coordinates_.columns if c not in o.report_["locked"] and not c.endswith("_beta")
                and np.ptp(o.coordinates_[c].to_numpy()) > 0]
        d = np.degrees(v.coordinates_[cols].to_numpy() - o.coordinates_[cols].to_numpy())
        print(f"  engines differ by at most {np.nanmax(np.abs(d)):.3f} deg, RMS per coordinate at most "
              f"{np.sqrt(np.nanmean(d ** 2, axis=0)).max():.3f} deg ({len(cols)} observed coordinates)")
    if tool_s is not None and ("opensim", "off") in runs:
        stage = runs["opensim", "off"][0]
        cols = ["pelvis_tilt", "pelvis_list", "ankle_angle_r", "lumbar_extension"]
        common = stage.coordinates_.index.intersection(tool_q.index)
        diff = max(float(np.degrees(np.nanmax(np.abs(stage.coordinates_.loc[common, c] - tool_q.loc[common, c]))))
                   for c in cols)
        print(f"largest tool-stage difference (pelvis, ankle, lumbar): {diff:.3f} deg "
              f"(the tool leaves arms unlocked and uses hard constraints)")


def vs_opensim(seconds: float, rate_hz: float) -> None:
    """Per-coordinate RMS difference between the engines, and RMSE vs truth of each."""
    from pathlib import Path as _P

    from biofatigue._opensim import opensim
    from biofatigue.calibration import ImuCalibration
    from biofatigue.ik import IKConfig, InverseKinematics
    from biofatigue.ik._virtual import DEFAULT_NOISE, WalkingMotion, virtual_recording
    from biofatigue.io import OrientationTable
    from biofatigue.model import load_model

    osim = opensim()
    rng = np.random.default_rng(2)
    thighs = ["femur_r_imu", "femur_l_imu"]
    mounting = {}
    for lab in LABELS + thighs:
        axis = rng.normal(size=3)
        mounting[lab] = tuple(np.degrees(axis / np.linalg.norm(axis) * np.radians(rng.uniform(3, 15))))
    base = load_model()
    with_thighs = osim.Model(base)
    with_thighs.finalizeConnections()
    for side, z in (("r", 0.07), ("l", -0.07)):
        body = with_thighs.getBodySet().get(f"femur_{side}")
        body.addComponent(osim.PhysicalOffsetFrame(f"femur_{side}_imu", body,
                                                   osim.Transform(osim.Vec3(0.0, -0.2, z))))
    with_thighs.finalizeConnections()
    cases = [("DUO-GAIT 6 sensors, thigh-less, default noise, project model", base, LABELS, {}),
             ("8 sensors incl. thighs, default noise, project model", with_thighs, LABELS + thighs, {})]
    ref = _P(__file__).resolve().parents[1] / ".." / "shared" / "reference" / "Rajagopal2016.osim"
    if ref.is_file():
        cases.append(("DUO-GAIT 6 sensors, thigh-less, default noise, official Rajagopal2016.osim, subtalar "
                      "unlocked", load_model(ref), LABELS, {"unlock": ("subtalar_angle_r", "subtalar_angle_l")}))
    motion = WalkingMotion(static_s=2.5, walk_s=seconds)
    for name, model, labels, cfg in cases:
        rec = virtual_recording(model, motion, labels, sampling_rate_hz=rate_hz, mounting_deg=mounting,
                                earth_heading_deg=40.0, noise=DEFAULT_NOISE, seed=4)
        cal = ImuCalibration().run(OrientationTable(rec.time_s, rec.labels, rec.quaternions_earth),
                                         model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
        out = {}
        for engine in ("opensim", "vectorised"):
            out[engine] = InverseKinematics(IKConfig(engine=engine, **cfg)).run(
                cal.model_, cal.orientations_, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2,
                static_window_s=cal.window_s_)
        o, v = out["opensim"].coordinates_, out["vectorised"].coordinates_
        tru = rec.true_coordinates.loc[o.index]
        cols = [c for c in o.columns if c not in out["opensim"].report_["locked"] and not c.endswith("_beta")
                and np.ptp(o[c].to_numpy()) > 0]
        print(f"{name}: {len(o)} frames; per coordinate: RMS vectorised-opensim | RMSE vs truth opensim / vectorised (deg)")
        for c in cols:
            d = np.degrees(np.sqrt(np.nanmean((v[c] - o[c]) ** 2)))
            eo = np.degrees(np.sqrt(np.nanmean((o[c] - tru[c]) ** 2)))
            ev = np.degrees(np.sqrt(np.nanmean((v[c] - tru[c]) ** 2)))
            print(f"  {c:18s} {d:6.3f} | {eo:6.2f} / {ev:6.2f}")


REPORTED = ["pelvis_tilt", "pelvis_list", "pelvis_rotation", "hip_flexion_r", "hip_adduction_r",
            "hip_rotation_r", "knee_angle_r", "ankle_angle_r", "subtalar_angle_r", "hip_flexion_l",
            "knee_angle_l", "lumbar_extension", "lumbar_bending"]


def _perturbed_model(model, *, lever_m=0.0, shank_deg=0.0, seed=11):
    """Copy of a calibrated model with sensor positions moved and shank frames rotated."""
    from scipy.spatial.transform import Rotation

    from biofatigue._opensim import opensim
    from biofatigue.model import offset_frames

    osim = opensim()
    rng = np.random.default_rng(seed)
    m = osim.Model(model)
    m.finalizeConnections()
    frames = offset_frames(m)
    for lab in ("pelvis_imu", "tibia_r_imu", "tibia_l_imu"):
        fr = frames[lab]
        if lever_m:
            d = rng.normal(size=3)
            t = fr.get_translation()
            p = np.array([t.get(0), t.get(1), t.get(2)]) + lever_m * d / np.linalg.norm(d)
            fr.set_translation(osim.Vec3(*map(float, p)))
        if shank_deg and lab != "pelvis_imu":
            o = fr.get_orientation()
            r = Rotation.from_euler("XYZ", [o.get(0), o.get(1), o.get(2)])
            axis = rng.normal(size=3)
            r = r * Rotation.from_rotvec(np.radians(shank_deg) * axis / np.linalg.norm(axis))
            fr.set_orientation(osim.Vec3(*map(float, r.as_euler("XYZ"))))
    m.finalizeConnections()
    return m


def _delayed(t, labels, quats, gyro, acc, which, delay_s):
    """Signals of sensors ``which`` as a clock ``delay_s`` late would report them."""
    from scipy.spatial.transform import Rotation, Slerp

    q, g, a = quats.copy(), gyro.copy(), acc.copy()
    ts = np.clip(t - delay_s, t[0], t[-1])
    for lab in which:
        j = labels.index(lab)
        q[:, j] = Slerp(t, Rotation.from_quat(quats[:, j], scalar_first=True))(ts).as_quat(scalar_first=True)
        for k in range(3):
            g[:, j, k] = np.interp(ts, t, gyro[:, j, k])
            a[:, j, k] = np.interp(ts, t, acc[:, j, k])
    return q, g, a


def accuracy(seconds: float, rate_hz: float, engine: str = "opensim") -> None:
    """RMSE vs truth of the IK stage under the settings listed in the module docstring."""
    from biofatigue._opensim import opensim
    from biofatigue.calibration import ImuCalibration
    from biofatigue.ik import IKConfig, InverseKinematics
    from biofatigue.ik._virtual import (DEFAULT_NOISE, HARSH_NOISE, VirtualSensorNoise, WalkingMotion,
                                        virtual_recording)
    from biofatigue.io import OrientationTable
    from biofatigue.model import load_model

    osim = opensim()
    base = load_model()
    motion = WalkingMotion(static_s=2.5, walk_s=seconds)
    rng = np.random.default_rng(2)
    thighs = ["femur_r_imu", "femur_l_imu"]
    with_thighs = osim.Model(base)
    with_thighs.finalizeConnections()  # before editing bodies of the copy (else mesh warnings)
    for side, z in (("r", 0.07), ("l", -0.07)):
        body = with_thighs.getBodySet().get(f"femur_{side}")
        body.addComponent(osim.PhysicalOffsetFrame(f"femur_{side}_imu", body,
                                                   osim.Transform(osim.Vec3(0.0, -0.2, z))))
    with_thighs.finalizeConnections()
    labels8 = LABELS + thighs
    mounting = {}
    for lab in labels8:
        axis = rng.normal(size=3)
        mounting[lab] = tuple(np.degrees(axis / np.linalg.norm(axis) * np.radians(rng.uniform(3, 15))))

    def case(noise, model=base, labels=LABELS):
        rec = virtual_recording(model, motion, labels, sampling_rate_hz=rate_hz, mounting_deg=mounting,
                                earth_heading_deg=40.0, noise=noise, seed=4)
        cal = ImuCalibration().run(OrientationTable(rec.time_s, rec.labels, rec.quaternions_earth),
                                         model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
        return rec, cal

    def score(name, rec, cal, cfg=None, model=None, quats=None, gyro=None, acc=None):
        table = cal.orientations_ if quats is None else OrientationTable(rec.time_s, rec.labels, quats)
        c = cfg or IKConfig()
        c.engine = engine
        ik = InverseKinematics(c).run(
            model or cal.model_, table, gyro_rad_s=rec.gyro_rad_s if gyro is None else gyro,
            acc_m_s2=rec.acc_m_s2 if acc is None else acc, static_window_s=cal.window_s_)
        est, tru = ik.coordinates_, rec.true_coordinates.loc[ik.coordinates_.index]
        row = [float(np.degrees(np.sqrt(np.nanmean((est[c] - tru[c]) ** 2)))) for c in REPORTED]
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in row) + f" | {abs(cal.heading_deg_ - 40.0):.2f} |",
              flush=True)

    print(f"engine {engine}; {motion.static_s:g} s standing + {seconds:g} s walking at {rate_hz:g} Hz, sensor mounting "
          f"3-15 deg, Earth heading 40 deg; RMSE vs truth (deg), last column = heading error (deg)")
    print("| setting | " + " | ".join(REPORTED) + " | heading |")
    print("|---|" + "---|" * (len(REPORTED) + 1))
    rec, cal = case(DEFAULT_NOISE)
    score("6 sensors, orientation-only IK (thigh-less off), default noise", rec, cal, IKConfig(thighless="off"))
    rec_c, cal_c = case(VirtualSensorNoise())
    score("6 sensors, thigh-less, clean", rec_c, cal_c)
    score("6 sensors, thigh-less, default noise", rec, cal)
    rec_h, cal_h = case(HARSH_NOISE)
    score("6 sensors, thigh-less, harsh noise", rec_h, cal_h)
    score("... default noise + 1.5 cm sacrum/shank sensor position errors", rec, cal,
          model=_perturbed_model(cal.model_, lever_m=0.015))
    score("... default noise + 2 deg shank calibration errors", rec, cal,
          model=_perturbed_model(cal.model_, shank_deg=2.0))
    q, g, a = _delayed(rec.time_s, rec.labels, cal.orientations_.quaternions, rec.gyro_rad_s, rec.acc_m_s2,
                       ["tibia_r_imu", "tibia_l_imu"], 0.002)
    score("... default noise + 2 ms shank clock offset", rec, cal, quats=q, gyro=g, acc=a)
    score("... default noise + all three", rec, cal, model=_perturbed_model(cal.model_, lever_m=0.015, shank_deg=2.0),
          quats=q, gyro=g, acc=a)
    from scipy.spatial.transform import Rotation

    q = cal.orientations_.quaternions.copy()
    j = rec.labels.index("tibia_r_imu")
    q[:, j] = (Rotation.from_rotvec([0.0, np.radians(8.0), 0.0])
               * Rotation.from_quat(q[:, j], scalar_first=True)).as_quat(scalar_first=True)
    score("... default noise + right shank Earth heading 8 deg off, search off", rec, cal,
          IKConfig(thighless_heading_search_deg=0.0), quats=q)
    score("... default noise + right shank Earth heading 8 deg off, search on", rec, cal, quats=q)
    rec8, cal8 = case(VirtualSensorNoise(), with_thighs, labels8)
    score("8 sensors incl. thighs (OpenSense set), clean", rec8, cal8)
    rec8n, cal8n = case(DEFAULT_NOISE, with_thighs, labels8)
    score("8 sensors incl. thighs, default noise", rec8n, cal8n)


if __name__ == "__main__":
    main()
