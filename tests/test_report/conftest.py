"""Fixtures of the report tests: one tiny run, its report built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from report_rundir import make_evaluation, make_report_run, reference_from_run


def pytest_addoption(parser):
    try:
        parser.addoption("--update-report-snapshots", action="store_true", default=False,
                         help="rewrite tests/test_report/snapshots/ from the current output "
                              "(or set BIOFATIGUE_UPDATE_SNAPSHOTS=1)")
    except ValueError:
        pass


@pytest.fixture(scope="session")
def report_run(tmp_path_factory) -> Path:
    return make_report_run(tmp_path_factory.mktemp("report") / "run")


@pytest.fixture(scope="session")
def built_report(report_run, tmp_path_factory):
    """``biofatigue report RUN --out DIR --reference ...`` run once: (out dir, CLI output)."""
    from click.testing import CliRunner

    from biofatigue.cli.main import cli

    tmp = tmp_path_factory.mktemp("report_out")
    ref = reference_from_run(report_run / "sub_01" / "st_control", 12.5, 0.02, tmp / "optogait.csv",
                             optogait=True)
    out = tmp / "out"
    ev = make_evaluation(tmp / "evaluation")
    res = CliRunner().invoke(cli, ["report", str(report_run), "--out", str(out), "--workers", "1",
                                    "--reference", f"sub_01/st_control={ref}", "--evaluation", str(ev)],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return out, res.output
