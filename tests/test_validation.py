"""Comparison of classifications with a reference."""

import numpy as np
import pandas as pd
import pytest

from ldpend.validation import agreement_table, confusion


def test_confusion_counts_and_na():
    pred = pd.array([True, True, False, False, True, None], dtype="boolean")
    ref = pd.array([True, False, False, True, True, True], dtype="boolean")
    m = confusion(pred, ref)
    assert m.loc["chaotic", "chaotic"] == 2 and m.loc["regular", "chaotic"] == 1
    assert m.loc["chaotic", "regular"] == 1 and m.loc["regular", "regular"] == 1
    assert m.values.sum() == 5  # the NA prediction is not counted
    with pytest.raises(ValueError, match="same length"):
        confusion([True], [True, False])


def test_agreement_table():
    rng = np.random.default_rng(0)
    ref = rng.random(400) < 0.4
    flips = rng.random(400) < 0.1
    table = pd.DataFrame({f"chaotic_{x}": pd.array(ref ^ flips, dtype="boolean") for x in "DRCS"})
    out = agreement_table(table, ref)
    assert list(out.index) == list("DRCS")
    assert out.loc["D", "agreement"] == pytest.approx(1 - flips.mean())
    assert out.loc["D", "n"] == 400
    assert out.loc["D", "false_chaotic"] == int(np.sum(~ref & flips))
    assert out.loc["D", "reference_fraction"] == pytest.approx(ref.mean())
    with pytest.raises(ValueError, match="chaotic_X"):
        agreement_table(table, ref, indicators=("X",))
