"""Helpers for the CLI tests: run a command in-process, checksum a folder."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def run(args: list[str], capsys) -> tuple[int, str, str]:
    """``biofatigue ARGS`` in this process: (exit status, stdout, stderr)."""
    from biofatigue.cli.main import main

    capsys.readouterr()
    rc = main([str(a) for a in args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def checksums(root: Path) -> dict[str, str]:
    """``{relative path: sha256}`` of every file (and ``-> target`` of every link) under root."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = "-> " + os.readlink(p)
            elif p.is_file():
                out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
            else:
                out[rel] = "dir"
    return out


def assert_one_line_error(rc: int, err: str, *fragments: str) -> None:
    """Exit status 2, one ``error:`` line on stderr holding every fragment, no traceback."""
    assert rc == 2, (rc, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, (f, err)


def write_mot(path: Path, columns: dict[str, list[float]], time: list[float],
              in_degrees: str | None = "yes", extra_header: str = "") -> Path:
    """A small tab-separated .mot as OpenSim writes it (``inDegrees`` left out for None)."""
    lines = ["motion", "version=1", f"nRows={len(time)}", f"nColumns={len(columns) + 1}"]
    if in_degrees is not None:
        lines.append(f"inDegrees={in_degrees}")
    if extra_header:
        lines.append(extra_header)
    lines += ["endheader", "\t".join(["time", *columns])]
    for i, t in enumerate(time):
        lines.append("\t".join([repr(t)] + [repr(v[i]) for v in columns.values()]))
    path.write_text("\n".join(lines) + "\n")
    return path
