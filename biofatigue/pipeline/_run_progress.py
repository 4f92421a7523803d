"""Progress of a run on the terminal: trials done, IK frames, frames/s and time left."""

from __future__ import annotations

import queue as queue_module
import time

from biofatigue.pipeline._reports import TrialReport
from biofatigue.pipeline._trials import Trial
from biofatigue.progress import progress


class RunProgress:
    """Progress of a run: trials done, frames/s and time left (``biofatigue.progress`` bars).

    The rate counts only trials that computed something in this run, so a resumed run's
    up-to-date trials do not make the estimate of the time left optimistic.

    Parameters
    ----------
    trials
        The run's trials (their ``n_samples`` are the frames to process).
    """

    def __init__(self, trials: list[Trial]) -> None:
        self.total_frames = sum(t.n_samples for t in trials)
        self.trials = progress(total=len(trials), desc="trials", unit="trial", position=0)
        self.frames = progress(total=self.total_frames, desc="IK frames", unit="frame", position=1)
        self.tic = time.perf_counter()
        self.trials_done = 0
        self.frames_done = 0
        self.frames_computed = 0

    def rate_and_left(self) -> tuple[float, float]:
        """(frames/s of the trials computed so far, seconds left); NaN before the first."""
        elapsed = time.perf_counter() - self.tic
        if not self.frames_computed or elapsed <= 0:
            return float("nan"), float("nan")
        rate = self.frames_computed / elapsed
        return rate, (self.total_frames - self.frames_done) / rate

    def trial_done(self, trial: Trial, report: TrialReport, count_frames: bool = False) -> None:
        """Count one finished trial (any status) and refresh frames/s and the time left;
        ``count_frames``: also advance the frames bar by the trial's frames (executors whose
        workers send no per-stage progress)."""
        self.trials_done += 1
        if count_frames:
            self.frames.update(trial.n_samples)
        self.frames_done += trial.n_samples
        if any(s.status == "ok" for s in report.stages):
            self.frames_computed += trial.n_samples
        rate, left = self.rate_and_left()
        if rate == rate:  # not NaN
            self.trials.set_postfix_str(f"{rate:.0f} frames/s, {_clock(left)} left", refresh=False)
        self.trials.update(1)

    def close(self) -> None:
        self.trials.close()
        self.frames.close()


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}"


def _drain(q, bar) -> None:
    while True:
        try:
            stage, frames = q.get_nowait()
        except (queue_module.Empty, EOFError, OSError):
            return
        if stage == "ik" and frames:
            bar.update(frames)
