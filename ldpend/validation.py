"""Comparing the LD indicators' classification with a reference classification (SALI).

The paper cites more than 90 % agreement of LD indicators with SALI from other systems; these
functions measure it here.  A reference is a boolean "chaotic" flag per point (NA allowed,
e.g. a failed integration); points unclassified by either side are left out of the counts.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .indicators import INDICATORS

__all__ = ["confusion", "agreement_table"]


def _flags(values, name):
    arr = pd.array(values, dtype="boolean")
    return np.asarray(arr.fillna(False), dtype=bool), np.asarray(~arr.isna(), dtype=bool)


def confusion(predicted, reference) -> pd.DataFrame:
    """2x2 confusion matrix of ``predicted`` against ``reference`` chaotic flags.

    Rows: reference (chaotic, regular); columns: predicted (chaotic, regular).  Points with NA
    on either side are not counted.
    """
    p, pk = _flags(predicted, "predicted")
    r, rk = _flags(reference, "reference")
    if p.shape != r.shape:
        raise ValueError(f"predicted and reference must have the same length, got {p.size} and {r.size}")
    k = pk & rk
    p, r = p[k], r[k]
    return pd.DataFrame([[int(np.sum(r & p)), int(np.sum(r & ~p))], [int(np.sum(~r & p)), int(np.sum(~r & ~p))]],
                        index=pd.Index(["chaotic", "regular"], name="reference"),
                        columns=pd.Index(["chaotic", "regular"], name="predicted"))


def agreement_table(classified: pd.DataFrame, reference, indicators=INDICATORS) -> pd.DataFrame:
    """Per indicator: agreement with the reference and the confusion counts.

    ``classified`` is the table of :func:`ldpend.classify` (columns ``chaotic_<X>``).  Columns of
    the result: ``n`` (points classified by both), ``agreement``, ``chaotic_fraction`` (indicator),
    ``reference_fraction``, and the counts ``both_chaotic``, ``false_chaotic`` (indicator chaotic,
    reference regular: the paper's misclassified points), ``false_regular``, ``both_regular``.
    """
    rows = []
    for name in indicators:
        col = f"chaotic_{name}"
        if col not in classified.columns:
            raise ValueError(f"classified has no column {col!r}; pass the table of ldpend.classify")
        m = confusion(classified[col], reference)
        n = int(m.values.sum())
        rows.append({"indicator": name, "n": n,
                     "agreement": (m.loc["chaotic", "chaotic"] + m.loc["regular", "regular"]) / n if n else np.nan,
                     "chaotic_fraction": m["chaotic"].sum() / n if n else np.nan,
                     "reference_fraction": m.loc["chaotic"].sum() / n if n else np.nan,
                     "both_chaotic": int(m.loc["chaotic", "chaotic"]), "false_chaotic": int(m.loc["regular", "chaotic"]),
                     "false_regular": int(m.loc["chaotic", "regular"]), "both_regular": int(m.loc["regular", "regular"])})
    return pd.DataFrame(rows).set_index("indicator")
