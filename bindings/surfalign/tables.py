"""Results as pandas DataFrames, for notebooks: `surfalign.to_pandas(result)`, or a
result's own `to_pandas()`. The columns are the fields the command line writes (a
screen's SCORES.csv, an alignment's JSON record, `multi --json`'s molecules), from the
same `to_dict` each result has, so a table and a file never disagree. pandas is not a
dependency of surfalign; this is the one place that imports it."""

from typing import Iterable

# Row numbers that a failed or missing value leaves empty: pandas' nullable integer,
# so a failed molecule's rank reads <NA>, not a float NaN beside whole numbers.
_NULLABLE_INTEGERS = ("rank", "conformer", "query_conformer", "n_matched", "index")


def _pandas():
    try:
        import pandas
    except ImportError:
        raise ImportError("to_pandas needs pandas, which surfalign does not install: "
                          "pip install pandas") from None
    return pandas


def _frame(rows: list, columns: Iterable[str]):
    pandas = _pandas()
    frame = pandas.DataFrame.from_records(rows, columns=list(columns))
    for column in _NULLABLE_INTEGERS:
        if column in frame:
            frame[column] = frame[column].astype("Int64")
    return frame


def to_pandas(result):
    """A DataFrame of a result, one row per:

    - library molecule of a `ScreenResult` (or an iterable of `Hit`), ranked first,
      failed ones last, with the columns of SCORES.csv (`surfalign screen --help`) and
      the molecule's 0-based `order` in the library;
    - pose of an iterable of `Alignment` (`surfalign.align`'s answer), with the fields
      of its JSON record but the matched pairs and the transform (they stay on the
      Alignment objects);
    - molecule of a `MultipleAlignment`, in the order given, with `pivot` True for
      the pivot, and the fields of `multi --json`'s molecules but the transform.
    """
    from .align import Alignment
    from .multi import MultipleAlignment
    from .screen import CSV_COLUMNS, Hit, ScreenResult
    if isinstance(result, MultipleAlignment):
        rows = [dict(m.to_dict(), pivot=k == result.pivot)
                for k, m in enumerate(result.molecules)]
        columns = ("name", "source", "index", "pivot", "score_to_pivot",
                   "score_to_consensus", "mean_pair_score", "n_pair_scores")
        return _frame(rows, columns)
    items = list(result.hits if isinstance(result, ScreenResult) else result)
    if not items and not isinstance(result, ScreenResult):
        return _pandas().DataFrame()        # no pose (align found none): no columns
    if all(isinstance(x, Hit) for x in items):
        return _frame([h.to_dict() for h in items], ("order", *CSV_COLUMNS))
    if all(isinstance(x, Alignment) for x in items):
        rows = [a.to_dict(matched=False) for a in items]
        return _frame(rows, ["rank", *(k for k in rows[0] if k not in ("rank", "transform"))])
    kinds = sorted({type(x).__name__ for x in items})
    raise TypeError("to_pandas takes a ScreenResult, a MultipleAlignment or a list of "
                    f"Alignment or Hit objects, not {', '.join(kinds)}")


__all__ = ["to_pandas"]
