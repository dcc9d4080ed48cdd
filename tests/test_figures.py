"""Figure functions that compute something (the rest are exercised by the book's notebooks)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ldpend import figures  # noqa: E402


def _levels():
    rows = []
    for alpha in (0.5, 1.0, 2.0):
        for sigma in (1.0, 4.0):
            for k, e in enumerate(np.linspace(-3.0, 10.0, 6)):
                frac = 0.1 * k * (2.0 - abs(np.log2(alpha))) / 2.0
                rows.append({"alpha": alpha, "sigma": sigma, "energy": e, "fraction_S": frac, "modality_S": 2,
                             "fraction_D": frac, "n_points": 100})
    df = pd.DataFrame(rows)
    # one level decided whole by the single-peak rule
    df.loc[(df.alpha == 2.0) & (df.sigma == 1.0) & (df.energy == -3.0), ["fraction_S", "modality_S"]] = [1.0, 1]
    return df


def test_max_chaos_map_takes_the_maximum_over_energy_per_pair():
    fig, table = figures.max_chaos_map(_levels())
    assert len(table) == 6
    row = table[(table.alpha == 1.0) & (table.sigma == 4.0)].iloc[0]
    assert row.max_fraction == 0.5 and row.energy == 10.0 and row.levels == 6
    # the single-peaked level wins the raw maximum, and is left out on request
    raw = table[(table.alpha == 2.0) & (table.sigma == 1.0)].iloc[0]
    assert raw.max_fraction == 1.0 and raw.energy == -3.0
    _, strict = figures.max_chaos_map(_levels(), two_peaked_only=True)
    row = strict[(strict.alpha == 2.0) & (strict.sigma == 1.0)].iloc[0]
    assert row.max_fraction == 0.25 and row.levels == 5
    img = fig.axes[0].images[0].get_array()
    assert img.shape == (2, 3) and np.nanmax(img) == 1.0


def test_max_chaos_maps_draws_one_panel_per_indicator_from_its_own_levels():
    lv = _levels().assign(modality_D=2)
    lv.loc[(lv.alpha == 0.5) & (lv.sigma == 1.0) & (lv.energy == 10.0), "fraction_D"] = 0.9
    fig, table = figures.max_chaos_maps(lv, ("D", "S"), two_peaked_only=True)
    assert sorted(table.indicator.unique()) == ["D", "S"] and len(table) == 12
    d = table[(table.indicator == "D") & (table.alpha == 0.5) & (table.sigma == 1.0)].iloc[0]
    s = table[(table.indicator == "S") & (table.alpha == 0.5) & (table.sigma == 1.0)].iloc[0]
    assert d.max_fraction == 0.9 and s.max_fraction < 0.9
    # the S panel leaves out its single-peaked level, the D panel (two peaks everywhere) none
    at = table[(table.alpha == 2.0) & (table.sigma == 1.0)].set_index("indicator").levels
    assert (at["S"], at["D"]) == (5, 6)
    panels = [ax for ax in fig.axes if ax.images]
    assert [ax.get_title() for ax in panels] == ["$D^n_L$", "$S^n_L$"]
    np.testing.assert_allclose(np.nanmax(panels[0].images[0].get_array()), 0.9)
    import pytest

    with pytest.raises(ValueError, match="empty"):
        figures.max_chaos_maps(lv, ())


def test_compare_fraction_curves_merges_common_levels():
    lv = _levels()
    a = lv[(lv.alpha == 1.0) & (lv.sigma == 1.0)]
    b = a.assign(fraction_S=a.fraction_S + 0.01).iloc[1:]
    from ldpend.model import DoublePendulum

    _, merged = figures.compare_fraction_curves({"a": a, "b": b}, DoublePendulum(1.0, 1.0))
    assert len(merged) == 5
    np.testing.assert_allclose(merged["b"] - merged["a"], 0.01)
    np.testing.assert_allclose(merged["se a"], np.sqrt(merged["a"] * (1 - merged["a"]) / 100))


def test_fraction_curves_by_sigma_splits_at_the_maximum_of_the_potential():
    from ldpend.model import DoublePendulum

    rows = []
    for sigma in (1.0, 4.0):
        h1, _, _, h4 = DoublePendulum(1.0, sigma).critical_energies()
        energies = list(np.linspace(h1, h4, 5, endpoint=False)) + [h4 + d for d in range(0, 101, 10)]
        for e in energies:
            frac = 0.8 * np.exp(-0.02 * (e - h4)) if e >= h4 else 0.8 * (e - h1) / (h4 - h1)
            rows.append({"alpha": 1.0, "sigma": sigma, "energy": e, "fraction_S": frac, "modality_S": 2})
    df = pd.DataFrame(rows)
    # a single-peaked level called fully chaotic: the raw maximum, not the two-peaked one
    df.loc[(df.sigma == 4.0) & (df.energy == df[df.sigma == 4.0].energy.min()), ["fraction_S", "modality_S"]] = [1.0, 1]
    fig, table = figures.fraction_curves_by_sigma(df)
    np.testing.assert_allclose(table.max_fraction_two_peaked, 0.8)
    assert table.max_fraction.tolist() == [0.8, 1.0]
    table.loc[1, "max_fraction"] = 0.8
    table.loc[1, "above_H4_at_max"] = 0.0
    assert list(table.sigma) == [1.0, 4.0] and (table.levels == 16).all()
    np.testing.assert_allclose(table.max_fraction, 0.8)
    np.testing.assert_allclose(table.above_H4_at_max, 0.0, atol=1e-12)
    np.testing.assert_allclose(table["fraction_at_H4+50"], 0.8 * np.exp(-1.0))
    left, right = fig.axes[0], fig.axes[1]
    assert len(left.lines) == 4 and len(right.lines) == 4  # a curve and the single-peak crosses per sigma
    assert len(left.lines[3].get_xdata()) == 1 and len(right.lines[3].get_xdata()) == 0
    assert len(left.lines[2].get_xdata()) == 4  # the curve skips the single-peaked level
    x = left.lines[0].get_xdata()
    assert x.min() == 0.0 and x.max() < 1.0  # normalised energy below H4
    assert right.lines[2].get_xdata().min() == 0.0


def test_fraction_curves_by_sigma_refuses_a_missing_alpha():
    import pytest

    with pytest.raises(ValueError, match="alpha"):
        figures.fraction_curves_by_sigma(_levels(), alpha=8.0)


def test_relative_differences_by_sali_counts_each_class_on_each_side():
    rng = np.random.default_rng(8)
    rows = []
    for energy, ld in ((1.0, 10.0), (2.0, 40.0)):  # two levels, each scaled by its own median LD
        for i in range(100):
            chaotic = i < 70
            d = 10 ** (rng.normal(-2.3, 0.2) if chaotic else rng.normal(-5.5, 0.5))
            rows.append({"alpha": 1.0, "sigma": 1.0, "energy": energy, "LD": ld, "D": d, "R": d, "C": d * ld / 1e-4,
                         "S": d * ld / 1e-8, "status": 0, "SALI_status": 0, "chaotic_SALI": chaotic})
    pts = pd.DataFrame(rows)
    fig, table = figures.relative_differences_by_sali(pts, 1e-4, deltas=(1e-2, 1e-3))
    t = table.set_index(["indicator", "delta"])
    for x in "DRCS":  # the same relative differences through each indicator's scale
        assert t.loc[(x, 1e-3), "chaotic_below"] == 0.0 and t.loc[(x, 1e-3), "regular_above"] == 0.0
        assert t.loc[(x, 1e-2), "chaotic_below"] == t.loc[("D", 1e-2), "chaotic_below"] > 0.9
        assert abs(t.loc[(x, 1e-2), "chaotic_median"] + 2.3) < 0.1 and abs(t.loc[(x, 1e-3), "regular_median"] + 5.5) < 0.2


def test_ld_map_is_the_forward_ld_over_the_section_and_nan_outside():
    import ldpend as L
    from ldpend.section import on_section, section_p1_max, section_state, section_theta1_max

    pend, energy = L.DoublePendulum(1.0, 1.0), 0.5  # below H3: the section ends at theta1 < pi
    th, p1, ld = figures.ld_map(pend, energy, 6, tau=3.0)
    assert ld.shape == (6, 6) and th[0] == 0.0 and th[-1] == section_theta1_max(pend, energy) < np.pi
    np.testing.assert_allclose(p1, -p1[::-1])
    assert p1[-1] == np.nanmax(section_p1_max(pend, energy, th))
    tt, pp = np.meshgrid(th, p1)
    inside = on_section(pend, energy, tt, pp)
    assert 0 < inside.sum() < inside.size and np.isnan(ld[:, -1]).all()  # no p1 at the section's turning point
    np.testing.assert_array_equal(np.isnan(ld), ~inside)
    direct = L.lagrangian_descriptor(pend, section_state(pend, energy, tt[inside], pp[inside]), tau=3.0)
    np.testing.assert_array_equal(ld[inside], direct)
    assert (direct > 0).all()
