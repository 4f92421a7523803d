"""Strict reading of the small CSV tables biofatigue reads (stride tables, subject info).

pandas accepts a row with more fields than the header without a word (the extra cells are
dropped, or the first column silently becomes the index); here such a row is an error naming the
file and line, as is a file pandas cannot parse.
"""

from __future__ import annotations

import csv
from os import PathLike
from pathlib import Path
from typing import Any

import pandas as pd

from biofatigue.errors import ValidationError


def check_row_widths(path: str | PathLike, *, what: str = "table") -> None:
    """Refuse a data row with more non-empty fields than the header line has names.

    Parameters
    ----------
    path
        A CSV file with one header line.
    what
        What the file is, for the message.

    Raises
    ------
    ValidationError
        Naming the file, the line and the field counts.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise ValidationError(f"cannot read {what}: the file is empty", path=path, line=1,
                                      expected="a header line", actual="0 bytes")
            width = len(header)
            for row in reader:
                if len(row) > width and any(c.strip() for c in row[width:]):
                    raise ValidationError(f"{what} row has more fields than the header names",
                                          path=path, line=reader.line_num,
                                          expected=f"{width} fields", actual=f"{len(row)} fields")
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ValidationError(f"cannot read {what}: {exc}", path=path) from None


def read_csv_strict(path: str | PathLike, *, what: str = "table", **kwargs: Any) -> pd.DataFrame:
    """``pandas.read_csv`` after :func:`check_row_widths`; parse errors become a ValidationError.

    Parameters
    ----------
    path
        The CSV file.
    what
        What the file is, for messages ("stride table", "subject info").
    **kwargs
        Passed to ``pandas.read_csv`` (``index_col=False`` is set: no column becomes the index).

    Returns
    -------
    DataFrame
    """
    check_row_widths(path, what=what)
    try:
        return pd.read_csv(path, index_col=False, **kwargs)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValidationError(f"cannot read {what}: {first}", path=path) from None
