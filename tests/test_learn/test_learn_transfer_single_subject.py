"""Issue 14.8: ``models transfer`` on a CVAE of one subject is refused in one line (no numpy
RuntimeWarning, no "nan%")."""

from __future__ import annotations

import warnings

from biofatigue.cli.main import main
from biofatigue.learn import train_models


def test_transfer_needs_two_subjects(run_factory, tmp_path, tiny_cfg, capsys):
    run = run_factory(tmp_path / "run", n_subjects=1)
    train_models(run, tiny_cfg(cvae=1), "cvae")
    (tmp_path / "truth").mkdir()
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        rc = main(["models", "transfer", str(run), "--truth", str(tmp_path / "truth")])
    err = capsys.readouterr().err
    assert rc == 2 and "at least two subjects" in err and "nan" not in err
    assert len(err.strip().splitlines()) == 1 and "config.json" in err
    assert not (run / "models" / "evaluation").exists()
