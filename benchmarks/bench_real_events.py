"""Gait events on the real TRIPOD treadmill recordings vs the pressure plate and OptoGait.

For every run and foot of ``../shared/real/tripod`` (or ``--tripod DIR``), for the detector's
default features and its alternatives, and for TRIPOD's own published IMU rule
(``tripod_events``, re-implemented here from its description):

- the median stance time and the median and mean stride time (non-outlier strides) against the
  Zebris pressure plate's report (its means; stance % x stride time: the best stance
  reference), and the mean stride time against OptoGait's over the same walk (steady strides:
  within 20 % of the median);
- per contact, the detected IC against OptoGait's (``Split``). ``SyncInfo.csv`` gives the IMU
  time of the first right-foot contact (the right foot sensor's accelerometer impact), so it
  aligns the right foot sensor's clock only: each Physilog sensor keeps its own clock (the left
  foot sensor's runs about 74 ms ahead of the right one's in ``PWS``: its step times disagree
  with the plate's and OptoGait's by that much). Right foot: the difference after ``SyncInfo.csv``
  (median), and after also removing a linear clock drift (intercept at the synchronised contact,
  drift, spread as median absolute deviation). Left foot: only the spread after fitting its own
  offset and drift.
- where ``SyncInfo.csv``'s contact and every detected IC lie against the accelerometer's heel
  impact (the largest acceleration-norm sample within 100 ms): ``sync_minus_impact_ms`` (the
  synchronised contact: TRIPOD marks the first step's impact peak, by its prominence rule or by
  hand) and ``ic_minus_impact_ms`` (median over the foot's contacts). When both are ~0, the
  per-contact difference to OptoGait is how the first step onto the belt differs from the
  steady ones, a single contact's offset that no IC rule changes.

Run: ``python benchmarks/bench_real_events.py [--tripod DIR] [--all-methods]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.signal import find_peaks

from biofatigue.datasets import read_sensor_file
from biofatigue.events import ImuEventConfig, ImuEventDetector

DEFAULT_TRIPOD = Path(__file__).resolve().parents[1] / ".." / "shared" / "real" / "tripod"
#: the sensor whose clock ``SyncInfo.csv`` aligns (TRIPOD: the right foot steps on first)
SYNC_FOOT = "right"
#: a detected IC pairs with OptoGait's nearest contact of the same foot within this (s)
MAX_PAIRING_S = 0.3


def zebris(path: Path) -> dict[str, float]:
    """The plate's report: the header holds "name, unit" pairs split by the value commas."""
    head, values = path.read_text(encoding="utf-8-sig").splitlines()[:2]
    h, v = head.split(","), values.split(",")
    out = {}
    for name, x in zip((h[i].strip() for i in range(1, len(h), 2)), v[1:]):
        try:
            out[name] = float(x)
        except ValueError:
            continue
    return out


def optogait(path: Path) -> pd.DataFrame:
    """One row per contact: foot (L/R), Split (IC on OptoGait's clock, s), TContact (s)."""
    o = pd.read_csv(path)
    o = o[o["L/R"].isin(["L", "R"])].copy()
    for c in ("Split", "TContact"):
        o[c] = pd.to_numeric(o[c], errors="coerce")
    return o


def tripod_events(data: pd.DataFrame, stance_threshold_rad_s: float = 1.6,
                  stance_min_samples: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(IC, FO) samples by TRIPOD's published IMU rule (``imu_event_detection.py``).

    Stance: gyroscope magnitude below ``stance_threshold_rad_s`` (TRIPOD's default start value
    for its per-run manual choice) for more than ``stance_min_samples``. Sagittal rate: the
    gyroscope axis of largest spread, signed so that most samples are negative, minus its mean
    (no net pitch change). Per step (stance start to stance start): FO = the most negative
    rate peak between the stance start and the foot's minimum pitch, IC = the first negative
    rate peak after its maximum pitch (peaks and pitch extrema of prominence 0.1).
    """
    gyr = data[["gyr_x_rad_s", "gyr_y_rad_s", "gyr_z_rad_s"]].to_numpy(dtype=float)
    t = data["time_s"].to_numpy(dtype=float)
    still = np.linalg.norm(gyr, axis=1) < stance_threshold_rad_s
    # a still run counts as stance after its first stance_min_samples samples, and not in its
    # last stance_min_samples
    stance = np.zeros_like(still)
    edges = np.flatnonzero(np.diff(np.r_[0, still.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a > 2 * stance_min_samples:
            stance[a + stance_min_samples:b - stance_min_samples] = True
    begins = np.flatnonzero(~stance[:-1] & stance[1:])
    g = gyr[:, int(np.argmax(gyr.std(axis=0)))]
    if np.sum(g > 0) > np.sum(g <= 0):
        g = -g
    g = g - (np.sum(g[1:] * np.diff(t)) / (t[-1] - t[0]))
    pitch = np.r_[0.0, np.cumsum(g[1:] * np.diff(t))]
    pitch_min, _ = find_peaks(-pitch, prominence=0.1)
    pitch_max, _ = find_peaks(pitch, prominence=0.1)
    ic, fo = [], []
    for a, b in zip(begins[:-1], begins[1:]):
        lo = pitch_min[(pitch_min > a) & (pitch_min <= b)]
        hi = pitch_max[(pitch_max > a) & (pitch_max <= b)]
        if len(lo) != 1 or len(hi) != 1 or hi[0] < lo[0]:
            continue
        f, _ = find_peaks(-g[a:lo[0]], prominence=0.1)
        i, _ = find_peaks(-g[hi[0]:b], prominence=0.1)
        if len(f) and len(i):
            fo.append(a + int(f[np.argmin(g[a + f])]))
            ic.append(hi[0] + int(i[0]))
    return np.array(ic, dtype=int), np.array(fo, dtype=int)


def _stance_and_stride(ic: np.ndarray, fo: np.ndarray, fs: float, max_stride_s: float = 2.0):
    """Median stance, median and mean stride time (s), count: IC-FO-IC sequences, steady strides."""
    stance, stride = [], []
    for a, b in zip(ic[:-1], ic[1:]):
        inside = fo[(fo > a) & (fo < b)]
        if len(inside) == 1 and (b - a) / fs < max_stride_s:
            stance.append((inside[0] - a) / fs)
            stride.append((b - a) / fs)
    stride = np.array(stride)
    ok = np.abs(stride - np.median(stride)) < 0.2 * np.median(stride)
    return (float(np.median(np.array(stance)[ok])), float(np.median(stride[ok])),
            float(np.mean(stride[ok])), int(ok.sum()))


#: the heel impact: the acceleration-norm maximum within this of an event (s)
IMPACT_WINDOW_S = 0.1


def _impact_offset_ms(time_s: np.ndarray, acc: np.ndarray, events_s: np.ndarray) -> np.ndarray:
    """Each event minus the acceleration-norm maximum within ``IMPACT_WINDOW_S`` of it (ms)."""
    norm = np.linalg.norm(acc, axis=1)
    out = []
    for e in np.atleast_1d(events_s):
        w = np.flatnonzero(np.abs(time_s - e) <= IMPACT_WINDOW_S)
        out.append(1000.0 * (e - time_s[w[np.argmax(norm[w])]]) if len(w) else np.nan)
    return np.array(out)


def _per_contact(ic_s: np.ndarray, ic_opto_s: np.ndarray, t_sync: float) -> dict[str, float]:
    """IC minus OptoGait's nearest IC: median, and after a linear drift (intercept, ppm, MAD)."""
    d = ic_s - ic_opto_s[np.abs(ic_s[:, None] - ic_opto_s[None, :]).argmin(axis=1)]
    ok = np.abs(d) < MAX_PAIRING_S
    slope, intercept = np.polyfit(ic_s[ok] - t_sync, d[ok], 1)
    resid = d[ok] - (intercept + slope * (ic_s[ok] - t_sync))
    return {"median_ms": 1000 * float(np.median(d[ok])), "intercept_ms": 1000 * float(intercept),
            "drift_ppm": 1e6 * float(slope), "mad_ms": 1000 * float(np.median(np.abs(resid))),
            "paired": int(ok.sum())}


def measure(tripod: Path, config: ImuEventConfig | None = None, *, method: str | None = None
            ) -> pd.DataFrame:
    """One row per run and foot (figures in s, differences in ms).

    ``method="tripod"`` measures :func:`tripod_events` instead of the detector.
    """
    config = config or ImuEventConfig()
    sync = pd.read_csv(tripod / "SyncInfo.csv")
    rows = []
    for run_dir in sorted((tripod / "Sub_FZ").iterdir()):
        run = run_dir.name
        z = zebris(run_dir / "Zebris" / "parameters.csv")
        o = optogait(run_dir / "OptoGait" / "optogait.csv")
        t_sync = float(sync.loc[sync.run == run, "ic_time"].iloc[0])
        offset = t_sync - float(o["Split"].iloc[0])      # OptoGait's first contact: the right foot's
        for foot, code in (("left", "LF"), ("right", "RF")):
            rec = read_sensor_file(run_dir / "IMU" / f"{code}.csv", channels=("gyr", "acc"))
            fs = 1.0 / float(np.median(np.diff(rec.time_s)))
            if method == "tripod":
                ic, fo = tripod_events(rec.data)
                stance_s, stride_s, stride_mean_s, n = _stance_and_stride(ic, fo, fs)
                label = "tripod"
            else:
                det = ImuEventDetector(config).run(rec.data, foot=foot, path=str(rec.path))
                s = det.strides_[~det.strides_["is_outlier"].astype(bool)]
                ic = det.ic_samples_
                stance_s, stride_s = float(s["stance_times"].median()), float(s["stride_times"].median())
                stride_mean_s = float(s["stride_times"].mean())
                n = len(s)
                label = f"{config.ic_method}/{config.fo_method}"
            ic_o = o.loc[o["L/R"] == code[0], "Split"].dropna().to_numpy() + offset
            pc = _per_contact(rec.time_s[ic], ic_o, t_sync)
            stance_plate = z[f"Stance phase {code[0]}"] / 100.0 * z["Stride time"]
            opto_stride = pd.to_numeric(o.loc[o["L/R"] == code[0], "StrideTime\\Cycle"],
                                        errors="coerce").dropna()
            opto_stride = opto_stride[(opto_stride - opto_stride.median()).abs()
                                      < 0.2 * opto_stride.median()]
            synced = foot == SYNC_FOOT
            acc = rec.data[[c for c in rec.data.columns if str(c).lower().startswith("acc")]].to_numpy(float)
            ic_impact = _impact_offset_ms(rec.time_s, acc, rec.time_s[ic])
            rows.append({
                "run": run, "foot": foot, "method": label, "strides": n,
                "stride_s": round(stride_s, 4), "stride_plate_s": z["Stride time"],
                "stride_mean_s": round(stride_mean_s, 4),
                "stride_mean_minus_plate_ms": round(1000 * (stride_mean_s - z["Stride time"]), 1),
                "stride_mean_minus_optogait_ms": round(1000 * (stride_mean_s - opto_stride.mean()), 1),
                "stance_s": round(stance_s, 4), "stance_plate_s": round(stance_plate, 3),
                "stance_minus_plate_ms": round(1000 * (stance_s - stance_plate), 1),
                "ic_minus_optogait_ms": round(pc["median_ms"], 1) if synced else np.nan,
                "ic_minus_optogait_at_sync_ms": round(pc["intercept_ms"], 1) if synced else np.nan,
                "ic_drift_removed_mad_ms": round(pc["mad_ms"], 1),
                "clock_drift_ppm": round(pc["drift_ppm"]),
                "contacts_paired": pc["paired"],
                "sync_minus_impact_ms": (round(float(_impact_offset_ms(rec.time_s, acc, np.array([t_sync]))[0]), 1)
                                         if synced else np.nan),
                "ic_minus_impact_ms": round(float(np.nanmedian(ic_impact)), 1),
                "contact_optogait_s": float(o.loc[o["L/R"] == code[0], "TContact"].median()),
            })
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tripod", type=Path, default=DEFAULT_TRIPOD)
    ap.add_argument("--all-methods", action="store_true",
                    help="also every alternative IC/FO feature of the detector")
    args = ap.parse_args()
    if not (args.tripod / "SyncInfo.csv").is_file():
        raise SystemExit(f"TRIPOD recordings not found at {args.tripod}")
    configs = [ImuEventConfig()]
    if args.all_methods:
        configs += [ImuEventConfig(ic_method=i, fo_method=f)
                    for i in ("first_minimum", "minimum", "zero_crossing")
                    for f in ("end_of_pushoff", "minimum", "steepest_descent")
                    if (i, f) != ("first_minimum", "end_of_pushoff")]
    tables = [measure(args.tripod, c) for c in configs] + [measure(args.tripod, method="tripod")]
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(pd.concat(tables, ignore_index=True).to_string(index=False))


if __name__ == "__main__":
    main()
