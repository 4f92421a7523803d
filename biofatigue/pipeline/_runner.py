"""Run a declared pipeline over the walking trials of a DUO-GAIT tree, resumably, in parallel.

Layout of a run directory::

    RUN_DIR/run.json                      provenance: pipeline (resolved), options, versions
    RUN_DIR/summary.csv                   one row per trial: status, frames, strides, timings
    RUN_DIR/subjects.csv                  height and mass used per subject
    RUN_DIR/gait_parameters.csv           the trials' gait-parameter aggregates, concatenated
    RUN_DIR/<sub>/<visit>_<condition>/    orientations.sto, model.osim, ik.mot, strides.csv,
                                          id.sto, ... and manifests/<stage>.json, trial.json

Each trial runs its stages in order in one worker process (:mod:`biofatigue.pipeline._trial_run`;
the terminal's progress bars: :mod:`biofatigue.pipeline._run_progress`); a stage whose manifest
matches its configuration, inputs and outputs is skipped. A stage that fails makes the stages that need it
``skipped``; independent stages (events) still run. Trials run in this process (``workers=1``),
in a local pool of worker processes started with ``spawn`` that import OpenSim themselves, or as
one task each on a ``dask.distributed`` cluster (:mod:`biofatigue.pipeline._dask`); the outputs
are the same bytes whichever runs them.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import queue as queue_module
import time
from os import PathLike
from pathlib import Path
from typing import Any

import pandas as pd

from biofatigue.errors import ValidationError
from biofatigue.pipeline._dask import connect, run_on_dask
from biofatigue.pipeline._reports import QUIET_ENV as _QUIET_ENV
from biofatigue.pipeline._reports import StageReport, TrialReport
from biofatigue.pipeline._run_progress import RunProgress, _drain
from biofatigue.pipeline._spec import PipelineSpec, check_scheduler_address, load_pipeline
from biofatigue.pipeline._steps import PARAMETERS_FILE, finite_or_none
from biofatigue.pipeline._trial_run import STATUSES, _init_worker, run_trial, set_progress_queue
from biofatigue.pipeline._trials import Trial, discover_trials, subject_table
from biofatigue.provenance import atomic_path, write_run_record


# ------------------------------------------------------------------------------ the whole run
SUMMARY_FIRST_COLUMNS = ("subject", "visit", "condition", "status", "frames", "strides",
                         "seconds", "peak_rss_mib", "message")


def _summary_row(report: TrialReport, stage_names: list[str]) -> dict[str, Any]:
    t = report.trial
    by = {s.stage: s for s in report.stages}
    frames = max((s.frames for s in report.stages), default=0)
    strides = by["events"].counts.get("strides", 0) if "events" in by else 0
    problems = []
    for s in report.stages:
        if s.status in ("failed", "skipped"):
            problems.append(f"{s.stage} {s.status}: {s.message}")
        problems += [f"{s.stage}: {w}" for w in s.warnings]
    row = {"subject": t["subject"], "visit": t["visit"], "condition": t["condition"],
           "status": report.status, "frames": frames, "strides": strides,
           "seconds": round(report.seconds, 3), "peak_rss_mib": round(report.peak_rss_mib, 1),
           "message": " | ".join(problems)}
    for name in stage_names:
        s = by.get(name)
        row[f"{name}_status"] = s.status if s else "not declared"
        row[f"{name}_s"] = round(s.seconds, 3) if s else float("nan")
    ik = by.get("ik")
    row["ik_failed_frames"] = ik.counts.get("failed_frames", 0) if ik else 0
    return row


class Preprocess:
    """The ``biofatigue preprocess`` run: every walking trial of a dataset through a pipeline.

    Parameters
    ----------
    pipeline
        Pipeline declaration (path or installed name).
    workers
        Worker processes (trials run in parallel); 1 runs in this process.
    subjects, visits
        Restrict the trials.
    model
        A user's ``.osim`` to use instead of the project's model (scaled per subject).
    force
        Recompute even what is up to date.
    scheduler
        Address of a ``dask.distributed`` scheduler (``tcp://HOST:PORT``): one task per trial on
        that cluster instead of the local pool; overrides the pipeline's ``[executor]`` table.

    Attributes
    ----------
    summary_
        DataFrame, one row per trial (also ``RUN_DIR/summary.csv``).
    subjects_
        Subject body data used (``RUN_DIR/subjects.csv``).
    reports_
        :class:`TrialReport` per trial.
    ok_
        True when every trial is complete.
    executor_
        ``local`` or ``dask``: what ran the trials.
    frames_, wall_s_
        Frames of the trials and the wall time of running them (s).
    """

    def __init__(self, pipeline: str | PathLike = "duo_gait", *, workers: int = 1,
                 subjects: list[str] | None = None, visits: list[str] | None = None,
                 model: str | PathLike | None = None, force: bool = False,
                 scheduler: str | None = None) -> None:
        self.pipeline = pipeline
        self.workers = workers
        self.subjects = subjects
        self.visits = visits
        self.model = model
        self.force = force
        self.scheduler = scheduler

    def executor(self, spec: PipelineSpec) -> tuple[str, str | None]:
        """Which executor runs the trials: ``("local", None)`` or ``("dask", address)``.

        ``scheduler`` (``--scheduler``) wins over the pipeline's ``[executor]`` table.

        Raises
        ------
        ValidationError
            A Dask executor without a scheduler address, or ``workers > 1`` with Dask (the
            cluster's workers run the trials; a local pool size would mean nothing).
        """
        if self.scheduler is not None:
            address = check_scheduler_address(self.scheduler, "--scheduler")
        elif spec.executor.kind == "dask":
            if spec.executor.scheduler is None:
                raise ValidationError("the dask executor needs a scheduler address",
                                      path=spec.path, column="executor.scheduler",
                                      expected="--scheduler tcp://HOST:PORT or [executor] "
                                               "scheduler = \"tcp://HOST:PORT\"", actual="none")
            address = spec.executor.scheduler
        else:
            return "local", None
        if self.workers != 1:
            raise ValidationError("--workers sizes the local process pool; with a Dask scheduler "
                                  "the cluster's workers run the trials", column="--workers",
                                  expected="1 (the default) with a Dask scheduler", actual=self.workers)
        return "dask", address

    def run(self, root: str | PathLike, run_dir: str | PathLike) -> Preprocess:
        """Process ``root`` into ``run_dir``; returns self (see the attributes)."""
        if not isinstance(self.workers, int) or self.workers < 1:
            raise ValidationError("invalid number of workers", column="workers",
                                  expected="an integer >= 1", actual=self.workers)
        spec = load_pipeline(self.pipeline)
        kind, address = self.executor(spec)
        model = None
        if self.model is not None:
            model = str(Path(self.model).resolve())
            if not Path(model).is_file():
                raise ValidationError("model file not found", path=self.model, expected="an .osim file")
        with contextlib.ExitStack() as stack:
            client = None
            if kind == "dask":
                # before anything is written: an unreachable scheduler leaves no run directory
                client = connect(address)
                stack.callback(client.close)
                # the cluster's workers open these paths themselves: absolute, as on shared storage
                root, run_dir = Path(root).resolve(), Path(run_dir).resolve()
            trials, subjects, reports, self.wall_s_ = self._run(client, root, run_dir, spec, kind,
                                                                address, model)
        run_dir = Path(run_dir)

        ordered = [reports[t.key] for t in trials]
        names = [s.name for s in spec.stages]
        summary = pd.DataFrame([_summary_row(r, names) for r in ordered])
        with atomic_path(run_dir / "summary.csv") as tmp:
            summary.to_csv(tmp, index=False)
        self._collect_parameters(run_dir, trials)
        self.summary_ = summary
        self.subjects_ = subjects
        self.reports_ = ordered
        self.ok_ = bool((summary["status"] == "ok").all())
        self.executor_ = kind
        self.frames_ = int(summary["frames"].sum())
        return self

    def _run(self, client, root, run_dir, spec: PipelineSpec, kind: str, address: str | None,
             model: str | None):
        """Discover the trials, write the run's records, run the trials.

        Returns the trials, the subjects' table, the reports per trial key and the run's wall time.
        """
        trials = discover_trials(root, subjects=self.subjects, visits=self.visits)
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        subjects = subject_table(root, sorted({t.subject for t in trials}))
        with atomic_path(run_dir / "subjects.csv") as tmp:
            subjects.to_csv(tmp, index=False)
        body = {r.subject: (finite_or_none(r.height_cm), finite_or_none(r.mass_kg))
                for r in subjects.itertuples()}
        write_run_record(run_dir, config={"pipeline": spec.to_dict()}, seed=None,
                         dataset_root=str(Path(root).resolve()), workers=self.workers,
                         executor={"kind": kind, "scheduler": address},
                         subjects=self.subjects, visits=self.visits, model=model,
                         trials=[t.key for t in trials])

        kwargs = {t.key: dict(height_cm=body[t.subject][0], mass_kg=body[t.subject][1],
                              base_model=model, force=self.force) for t in trials}
        tic = time.perf_counter()
        bars = RunProgress(trials)
        try:
            if kind == "dask":
                reports = run_on_dask(client, trials, spec, run_dir, kwargs,
                                      lambda t, r: bars.trial_done(t, r, count_frames=True), run_trial)
            elif self.workers == 1:
                reports = self._run_here(trials, spec, run_dir, kwargs, bars)
            else:
                reports = self._run_parallel(trials, spec, run_dir, kwargs, bars)
        finally:
            bars.close()
        return trials, subjects, reports, time.perf_counter() - tic

    @staticmethod
    def _run_here(trials, spec, run_dir, kwargs, bars) -> dict[str, TrialReport]:
        reports = {}
        local: queue_module.SimpleQueue = queue_module.SimpleQueue()
        set_progress_queue(local)
        quiet_before = os.environ.get(_QUIET_ENV)
        os.environ[_QUIET_ENV] = "1"  # only this run's bars, not the stages' own
        try:
            for t in trials:
                reports[t.key] = run_trial(t, spec, run_dir, **kwargs[t.key])
                _drain(local, bars.frames)
                bars.trial_done(t, reports[t.key])
        finally:
            set_progress_queue(None)
            if quiet_before is None:
                os.environ.pop(_QUIET_ENV, None)
            else:
                os.environ[_QUIET_ENV] = quiet_before
        return reports

    def _run_parallel(self, trials, spec, run_dir, kwargs, bars):
        mp = multiprocessing.get_context("spawn")
        progress_queue = mp.Queue()
        env = {k: v for k, v in os.environ.items() if k.startswith("BIOFATIGUE_")}
        env["BIOFATIGUE_LOG_LEVEL"] = str(logging.getLogger().getEffectiveLevel())
        # Each trial runs with one math-library thread in whichever process runs it
        # (run_trial, biofatigue/_threads.py): outputs do not depend on --workers or on the
        # machine's core count, and N workers do not oversubscribe N cores.
        return self._pool(mp, progress_queue, env, trials, spec, run_dir, kwargs, bars)

    def _pool(self, mp, progress_queue, env, trials, spec, run_dir, kwargs, bars):
        reports = {}
        with cf.ProcessPoolExecutor(max_workers=min(self.workers, len(trials)), mp_context=mp,
                                    initializer=_init_worker, initargs=(progress_queue, env)) as pool:
            # longest trials first, so that no worker is left with a long one at the end
            longest_first = sorted(trials, key=lambda t: -t.n_samples)
            futures = {pool.submit(run_trial, t.to_dict(), spec, str(run_dir), **kwargs[t.key]): t
                       for t in longest_first}
            pending = set(futures)
            while pending:
                finished, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
                _drain(progress_queue, bars.frames)
                for fut in finished:
                    t = futures[fut]
                    try:
                        reports[t.key] = fut.result()
                    except cf.process.BrokenProcessPool as exc:
                        reports[t.key] = TrialReport(t.to_dict(), [StageReport(
                            "worker", "failed", message=f"worker process died: {exc}")], 0.0)
                    bars.trial_done(t, reports[t.key])
            _drain(progress_queue, bars.frames)
        return reports

    @staticmethod
    def _collect_parameters(run_dir: Path, trials: list[Trial]) -> None:
        frames = [pd.read_csv(p) for t in trials
                  if (p := run_dir / t.subject / t.name / PARAMETERS_FILE).is_file()]
        if frames:
            with atomic_path(run_dir / PARAMETERS_FILE) as tmp:
                pd.concat(frames, ignore_index=True).to_csv(tmp, index=False, float_format="%.6g")


__all__ = ["STATUSES", "Preprocess", "RunProgress", "StageReport", "TrialReport", "run_trial"]
