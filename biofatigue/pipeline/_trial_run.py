"""One trial through the declared stages, in whichever process runs it.

Each stage whose manifest matches its configuration, inputs and outputs is skipped; a stage that
fails makes the stages that need it ``skipped``. A worker process of a local pool starts with
:func:`_init_worker` (logging, progress queue, OpenSim); the stages report their frames to that
queue.
"""

from __future__ import annotations

import logging
import os
import sys
import time
import traceback
from os import PathLike
from pathlib import Path

from biofatigue._opensim import opensim
from biofatigue._threads import one_math_thread
from biofatigue.errors import ValidationError
from biofatigue.pipeline._manifest import (
    hash_files,
    is_up_to_date,
    manifest_path,
    read_manifest,
    stage_hash,
    write_manifest,
)
from biofatigue.pipeline._reports import QUIET_ENV as _QUIET_ENV
from biofatigue.pipeline._reports import StageReport, TrialReport
from biofatigue.pipeline._spec import PipelineSpec, load_pipeline
from biofatigue.pipeline._steps import STEPS, TrialContext
from biofatigue.pipeline._trials import Trial
from biofatigue.provenance import write_json_atomic

# the name these messages have always carried in the log
log = logging.getLogger("biofatigue.pipeline._runner")

#: Stage statuses: computed now, up to date from an earlier run, failed, not run (prerequisite).
STATUSES = ("ok", "done", "failed", "skipped")

_PROGRESS_QUEUE = None  # set in worker processes by _init_worker, here by set_progress_queue


def set_progress_queue(q) -> None:
    """Where this process's stages report their frames (None: nowhere)."""
    global _PROGRESS_QUEUE
    _PROGRESS_QUEUE = q


def _reset_peak_rss() -> bool:
    """Reset this process's peak-RSS counter (Linux ``clear_refs``), so that the peak read after a
    trial is that trial's, not the largest of every trial the worker ran before."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _peak_rss_mib() -> float:
    """Peak resident memory of this process since the last :func:`_reset_peak_rss` (MiB)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        import resource  # lazy: POSIX only (absent on Windows)
    except ImportError:  # not a POSIX system
        return float("nan")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def _progress(stage: str, frames: int) -> None:
    if _PROGRESS_QUEUE is not None:
        _PROGRESS_QUEUE.put((stage, frames))


def _init_worker(progress_queue, env: dict[str, str]) -> None:
    """Worker start-up: same logging/quiet settings as the parent, progress queue."""
    global _PROGRESS_QUEUE
    os.environ.update(env)
    os.environ[_QUIET_ENV] = "1"  # the stages' own bars would garble the parent's
    _PROGRESS_QUEUE = progress_queue
    logging.basicConfig(level=int(env.get("BIOFATIGUE_LOG_LEVEL", logging.WARNING)),
                        format="%(levelname)s %(name)s: %(message)s")

    opensim()  # each worker imports and configures OpenSim itself


@one_math_thread()
def run_trial(trial: Trial | dict, spec: PipelineSpec | str, run_dir: str | PathLike, *,
              height_cm: float | None = None, mass_kg: float | None = None,
              base_model: str | None = None, force: bool = False) -> TrialReport:
    """Run (or skip what is done of) every stage of ``spec`` on one trial.

    Parameters
    ----------
    trial
        The :class:`Trial` (or its dict).
    spec
        The pipeline, or the path/name of its declaration.
    run_dir
        Run directory; outputs go to ``run_dir/<subject>/<visit>_<condition>/``.
    height_cm, mass_kg
        Body data for model scaling (``None``: unscaled).
    base_model
        A user's ``.osim`` to use instead of the project's model.
    force
        Recompute every stage even when its manifest says it is done.

    Returns
    -------
    TrialReport
        Never raises for a stage's failure: it is reported with its message.
    """
    tic = time.perf_counter()
    _reset_peak_rss()
    trial = Trial.from_dict(trial) if isinstance(trial, dict) else trial
    spec = load_pipeline(spec) if isinstance(spec, (str, PathLike)) else spec
    out_dir = Path(run_dir) / trial.subject / trial.name
    out_dir.mkdir(parents=True, exist_ok=True)
    _remove_temporaries(out_dir, ("trial.json",))  # of a process killed while writing it
    ctx = TrialContext(trial=trial, out_dir=out_dir, height_cm=height_cm, mass_kg=mass_kg,
                       base_model=base_model, progress=_progress)
    reports: dict[str, StageReport] = {}
    for stage in spec.stages:
        step = STEPS[stage.uses]
        blocked = [n for n in step.needs if reports.get(n) is None or reports[n].status not in ("ok", "done")]
        if blocked:
            reports[stage.name] = StageReport(stage.name, "skipped",
                                              message=f"needs {', '.join(blocked)}, which did not run")
            continue
        reports[stage.name] = _run_stage(ctx, stage, step, force)
    report = TrialReport(trial=trial.to_dict(), stages=list(reports.values()),
                         seconds=time.perf_counter() - tic, peak_rss_mib=_peak_rss_mib())
    write_json_atomic(out_dir / "trial.json", {
        "trial": trial.to_dict(), "status": report.status,
        "stages": [{k: v for k, v in vars(s).items()} for s in report.stages]})
    return report


def _remove_temporaries(folder: Path, names) -> None:
    """Remove what a process killed while writing ``names`` left: the hidden temporaries of
    :func:`biofatigue.provenance.atomic_path` (``.<stem>.<random><suffix>``), which a rename
    never reached. Only the stage being recomputed writes them, so none is in use."""
    for name in names:
        target = Path(name)
        for tmp in folder.glob(f".{target.stem}.*{target.suffix or '.tmp'}"):
            if tmp.is_file():
                tmp.unlink(missing_ok=True)


def _run_stage(ctx: TrialContext, stage, step, force: bool) -> StageReport:
    tic = time.perf_counter()
    mpath = manifest_path(ctx.out_dir, stage.name)
    try:
        inputs = hash_files(step.inputs(ctx, stage.params))
        context = step.context(ctx)
        chash = stage_hash(stage.config_hash(), context)
        manifest = read_manifest(mpath)
        done, why = is_up_to_date(manifest, chash, inputs, ctx.out_dir, tuple(step.outputs))
        if done and not force:
            out = manifest.get("outcome", {})
            ctx.progress(stage.name, int(out.get("frames", 0)))
            return StageReport(stage.name, "done", seconds=time.perf_counter() - tic,
                               frames=int(out.get("frames", 0)), counts=out.get("counts", {}),
                               notes=out.get("notes", []), warnings=out.get("warnings", []),
                               message="up to date")
        log.info("%s %s: computing (%s)", ctx.trial.key, stage.name, "forced" if force else why)
        # Invalidate first: a crash from here on leaves no manifest, so the stage reruns.
        mpath.unlink(missing_ok=True)
        for name in step.outputs:
            (ctx.out_dir / name).unlink(missing_ok=True)
        _remove_temporaries(ctx.out_dir, step.outputs)
        _remove_temporaries(mpath.parent, (mpath.name,))
        outcome = step.run(ctx, stage.params)
        written = [ctx.out_dir / n for n in step.outputs if (ctx.out_dir / n).is_file()]
        seconds = time.perf_counter() - tic
        summary = {"frames": outcome.frames, "counts": outcome.counts, "notes": outcome.notes,
                   "warnings": outcome.warnings}
        write_manifest(mpath, stage=stage.name, uses=stage.uses, params=stage.params_dict(),
                       config_hash=chash, context=context, inputs=inputs, outputs=written,
                       timing_s=seconds, outcome=summary)
        return StageReport(stage.name, "ok", seconds=seconds, frames=outcome.frames,
                           counts=outcome.counts, notes=outcome.notes, warnings=outcome.warnings)
    except ValidationError as exc:
        message = str(exc)
    except Exception as exc:  # noqa: BLE001 - any stage error is reported per trial, the run goes on
        message = f"{type(exc).__name__}: {str(exc).strip()[:500]}"
        log.debug("%s %s failed:\n%s", ctx.trial.key, stage.name, traceback.format_exc())
    log.warning("%s %s failed: %s", ctx.trial.key, stage.name, message)
    return StageReport(stage.name, "failed", seconds=time.perf_counter() - tic, message=message)
