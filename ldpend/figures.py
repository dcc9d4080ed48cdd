"""One function per figure of the paper (and of the book), used by the notebooks, the CLI and the tests.

Each function computes what it draws from the library (nothing is hard-coded), returns the
matplotlib figure together with the numbers it shows, and leaves saving to the caller.  The
paper's figures are described by their captions in ``paper.tex``; the colours follow them:
orange for chaotic, blue for regular, a red line for a threshold, magenta markers for
equilibria.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .indicators import INDICATORS, chaos_indicators
from .model import DoublePendulum
from .section import poincare_section, sample_section, section_p1_max, section_state, section_theta1_max

__all__ = ["CHAOTIC", "REGULAR", "fig1_diagram", "fig2_potential", "section_orbits", "fig3_section_indicators",
           "fig4_classification", "ld_map", "plot_ld_map", "plot_section", "fig6_fraction_vs_energy", "fig7_fits",
           "validation_map", "compare_fraction_curves", "max_chaos_map", "max_chaos_maps",
           "fraction_curves_by_sigma"]

CHAOTIC = "tab:orange"
REGULAR = "tab:blue"


def _plt():
    import matplotlib.pyplot as plt  # the backend is the caller's: inline in notebooks, Agg when headless

    return plt


def fig1_diagram(theta1=0.6, theta2=1.1, alpha=1.0):
    """Figure 1: the double pendulum, with lengths l1, l2, masses m1, m2 and angles θ1, θ2 from the vertical."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.2, 4.6))
    l1, l2 = alpha, 1.0
    p0 = np.array([0.0, 0.0])
    p1 = p0 + l1 * np.array([math.sin(theta1), -math.cos(theta1)])
    p2 = p1 + l2 * np.array([math.sin(theta2), -math.cos(theta2)])
    ax.plot([-0.35, 0.35], [0, 0], color="0.3", lw=3)
    for x in np.linspace(-0.3, 0.3, 7):
        ax.plot([x, x + 0.08], [0, 0.08], color="0.5", lw=1)
    ax.plot(*zip(p0, p1, p2), color="k", lw=2)
    ax.plot(*p1, "o", ms=16, color="tab:red", zorder=3)
    ax.plot(*p2, "o", ms=12, color="tab:red", zorder=3)
    for start, length in ((p0, l1), (p1, 0.8 * l2)):
        ax.plot([start[0], start[0]], [start[1], start[1] - length], ls="--", color="0.5", lw=1)
    for centre, th, r, label in ((p0, theta1, 0.35, r"$\theta_1$"), (p1, theta2, 0.3, r"$\theta_2$")):
        arc = np.linspace(0, th, 30)
        ax.plot(centre[0] + r * np.sin(arc), centre[1] - r * np.cos(arc), color="tab:blue", lw=1.2)
        ax.text(centre[0] + 1.25 * r * math.sin(th / 2), centre[1] - 1.25 * r * math.cos(th / 2), label,
                color="tab:blue", ha="center", va="center", fontsize=12)
    for a, b, th, label in ((p0, p1, theta1, r"$l_1$"), (p1, p2, theta2, r"$l_2$")):
        normal = np.array([math.cos(th), math.sin(th)])  # perpendicular to the rod, on its outer side
        ax.text(*(0.5 * (a + b) + 0.13 * normal), label, fontsize=12, ha="center", va="center")
    ax.text(*(p1 + np.array([0.12, 0.05])), r"$m_1$", fontsize=12)
    ax.text(*(p2 + np.array([0.1, 0.05])), r"$m_2$", fontsize=12)
    ax.text(0.05, 0.15, r"$g\downarrow$", fontsize=11, transform=ax.transAxes)
    ax.set_aspect("equal")
    ax.set_xlim(-0.6, max(p2[0], p1[0]) + 0.5)
    ax.set_ylim(min(p2[1], p1[1]) - 0.35, 0.25)
    ax.axis("off")
    return fig


def fig2_potential(pend: DoublePendulum, n=301):
    """Figure 2: contours of the potential V(θ1, θ2) with the four equilibria marked.

    Magenta squares for the saddles (σ2, σ3), a circle for the minimum (σ1), a diamond for the
    maximum (σ4), over θ1, θ2 in [-π, 3π/2] so that every equilibrium lies inside.
    Returns the figure and a table of the equilibria (energy, stability type).
    """
    plt = _plt()
    th = np.linspace(-math.pi, 1.5 * math.pi, n)
    t1, t2 = np.meshgrid(th, th, indexing="xy")
    v = pend.potential(t1, t2)
    fig, ax = plt.subplots(figsize=(5.6, 4.6))
    cs = ax.contourf(t1, t2, v, levels=30, cmap="viridis")
    ax.contour(t1, t2, v, levels=[e for e in sorted(set(pend.critical_energies()))], colors="w", linewidths=0.8)
    fig.colorbar(cs, ax=ax, label=r"$\mathcal{V}(\theta_1, \theta_2)$")
    marker = {"center×center": "o", "saddle×center": "s", "saddle×saddle": "D"}
    rows = []
    for eq in pend.equilibria():
        for dx in (0.0, 2 * math.pi):
            for dy in (0.0, 2 * math.pi):
                x, y = eq.state[0] + dx, eq.state[1] + dy
                if x <= th[-1] and y <= th[-1]:
                    ax.plot(x, y, marker[eq.stability], ms=9, mfc="none", mec="magenta", mew=2)
        rows.append({"equilibrium": eq.name, "theta1": eq.state[0], "theta2": eq.state[1], "energy": eq.energy,
                     "stability": eq.stability})
    ax.set_xlabel(r"$\theta_1$")
    ax.set_ylabel(r"$\theta_2$")
    ax.set_title(rf"$\alpha = {pend.alpha:g}$, $\beta = {pend.beta:g}$")
    return fig, pd.DataFrame(rows)


def section_orbits(pend, energy, n_orbits, t_max, seed=0, rtol=1e-10):
    """Crossings of ``n_orbits`` orbits with seeded starting points (:func:`ldpend.poincare_section`)."""
    pts = sample_section(pend, energy, n_orbits, seed)
    return poincare_section(pend, energy, pts[:, 0], pts[:, 1], t_max, rtol=rtol, atol=rtol)


def plot_section(ax, crossings, symmetric=True, **kw):
    """Draw Poincaré crossings (θ1 folded to [0, π] by the section's symmetry when ``symmetric``)."""
    th = crossings["theta1"].to_numpy()
    p1 = crossings["p1"].to_numpy()
    if symmetric:
        # (θ1, p1) -> (-θ1, p1) maps the section to itself (time reversal): show θ1 in [0, π]
        th = np.abs(th)
    style = dict(s=0.3, color="0.35", alpha=0.5, linewidths=0, rasterized=True)
    style.update(kw)
    ax.scatter(th, p1, **style)
    ax.set_xlabel(r"$\theta_1$")
    ax.set_ylabel(r"$p_1$")
    ax.set_xlim(0, math.pi)


def _boundary(ax, pend, energy):
    th = np.linspace(0, section_theta1_max(pend, energy), 400)
    pm = section_p1_max(pend, energy, th)
    ax.plot(th, pm, color="k", lw=0.8)
    ax.plot(th, -pm, color="k", lw=0.8)


def fig3_section_indicators(pend, energy, chaotic, regular, crossings, **kw):
    """Figure 3: A) the Poincaré section with a chaotic (orange) and a regular (blue) point;
    B) the indicators D, R, C, S of those two points (paper's settings unless overridden by ``kw``).

    Returns the figure and the indicator table of the two points.
    """
    plt = _plt()
    table = chaos_indicators(pend, energy, [chaotic[0], regular[0]], [chaotic[1], regular[1]], **kw)
    table.insert(0, "point", ["chaotic", "regular"])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2), gridspec_kw={"width_ratios": [1.3, 1]})
    plot_section(ax, crossings)
    _boundary(ax, pend, energy)
    ax.plot(*chaotic, "o", color=CHAOTIC, ms=9, mec="k", label="chaotic")
    ax.plot(*regular, "o", color=REGULAR, ms=9, mec="k", label="regular")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(rf"A) $\alpha={pend.alpha:g}$, $\sigma={pend.sigma:g}$, $\mathcal{{H}}_0={energy:g}$")
    x = np.arange(len(INDICATORS))
    for k, (colour, row) in enumerate(zip((CHAOTIC, REGULAR), table.itertuples())):
        vals = [math.log10(getattr(row, name)) for name in INDICATORS]
        bx.bar(x + (k - 0.5) * 0.38, vals, 0.38, color=colour, label=row.point)
    bx.set_xticks(x, [f"${n}^n_L$" for n in INDICATORS])
    bx.set_ylabel(r"$\log_{10}$ indicator")
    bx.set_title(r"B) chaos indicators ($\tau = %g$)" % table.attrs["tau"])
    bx.legend(fontsize=8)
    fig.tight_layout()
    return fig, table


def fig4_classification(pend, energy, table, classification, crossings, truth=None, indicators=("D", "S")):
    """Figure 4: for each indicator, the histogram of log10 values with the threshold (red line) and
    the classified ensemble over the Poincaré section (orange chaotic, blue regular).

    ``truth`` (optional, boolean chaotic flags from an independent method such as SALI) marks the
    points an indicator calls chaotic that the reference calls regular with red dots, the paper's
    "misclassified" points.  Returns the figure and a per-indicator summary.
    """
    plt = _plt()
    fig, axes = plt.subplots(len(indicators), 2, figsize=(10, 4 * len(indicators)),
                             gridspec_kw={"width_ratios": [1, 1.3]}, squeeze=False)
    rows = []
    letters = "ABCDEFGH"
    for k, name in enumerate(indicators):
        th = classification.thresholds[name]
        hx, sx = axes[k]
        hx.bar(th.centers, th.counts, width=np.diff(th.edges), color="0.6", edgecolor="0.3", lw=0.4)
        if np.isfinite(th.log10_threshold):
            hx.axvline(th.log10_threshold, color="red", lw=2)
        hx.set_xlabel(rf"$\log_{{10}} {name}^n_L$")
        hx.set_ylabel("points")
        hx.set_title(f"{letters[2 * k]}) {name}: threshold 10^{th.log10_threshold:.2f}, "
                     f"chaotic {classification.fractions[name]:.3f}")
        plot_section(sx, crossings)
        flags = classification.table[f"chaotic_{name}"].to_numpy(dtype=object)
        cha = np.array([f is True for f in flags])
        reg = np.array([f is False for f in flags])
        sx.scatter(table["theta1"][reg], table["p1"][reg], s=6, color=REGULAR, linewidths=0, label="regular")
        sx.scatter(table["theta1"][cha], table["p1"][cha], s=6, color=CHAOTIC, linewidths=0, label="chaotic")
        n_mis = 0
        if truth is not None:
            truth_arr = np.asarray(pd.array(truth, dtype="boolean").fillna(False), dtype=bool)
            mis = cha & ~truth_arr
            n_mis = int(mis.sum())
            sx.scatter(table["theta1"][mis], table["p1"][mis], s=22, facecolor="none", edgecolor="red", lw=1.2,
                       label=f"chaotic by {name}, regular by SALI ({n_mis})")
        _boundary(sx, pend, energy)
        sx.legend(loc="upper right", fontsize=7, markerscale=2)
        sx.set_title(f"{letters[2 * k + 1]}) classified by {name}")
        rows.append({"indicator": name, "threshold": th.threshold, "log10_threshold": th.log10_threshold,
                     "modality": th.modality, "chaotic_fraction": classification.fractions[name],
                     "chaotic_by_indicator_regular_by_reference": n_mis if truth is not None else np.nan})
    fig.tight_layout()
    return fig, pd.DataFrame(rows).set_index("indicator")


def ld_map(pend, energy, n_grid, tau, **kw):
    """The forward LD on an ``n_grid`` × ``n_grid`` grid over the section (NaN outside it).

    Returns (theta1 grid, p1 grid, LD array of shape (n_grid, n_grid)).
    """
    from .descriptors import lagrangian_descriptor
    from .section import on_section

    th = np.linspace(0.0, section_theta1_max(pend, energy), n_grid)
    pmax = float(np.nanmax(section_p1_max(pend, energy, th)))
    p1 = np.linspace(-pmax, pmax, n_grid)
    tt, pp = np.meshgrid(th, p1, indexing="xy")
    inside = on_section(pend, energy, tt, pp)
    ld = np.full(tt.shape, np.nan)
    ld[inside] = lagrangian_descriptor(pend, section_state(pend, energy, tt[inside], pp[inside]), tau=tau, **kw)
    return th, p1, ld


def plot_ld_map(th, p1, ld, title=""):
    """Draw an LD map from :func:`ld_map`."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.6))
    im = ax.pcolormesh(th, p1, ld, shading="auto", cmap="inferno")
    fig.colorbar(im, ax=ax, label=r"$\mathcal{L}_f$")
    ax.set_xlabel(r"$\theta_1$")
    ax.set_ylabel(r"$p_1$")
    ax.set_title(title)
    return fig


def _critical_lines(ax, pend):
    for k, (name, h) in enumerate(zip(("H1", "H2", "H3", "H4"), pend.critical_energies())):
        ax.axvline(h, color="k", ls=":", lw=1)
        ax.text(h, 1.01 + 0.06 * (k % 2), rf"$\mathcal{{{name[0]}}}_{name[1]}$", transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=9)


def fig6_fraction_vs_energy(levels, pend, marks, sections, indicator="S"):
    """Figure 6: chaotic fraction against energy by one indicator, H1..H4 dotted, ``marks`` (energies)
    as yellow dots, and below them the Poincaré sections ``sections`` (crossings at those energies)."""
    plt = _plt()
    lv = levels[(levels["alpha"] == pend.alpha) & (levels["sigma"] == pend.sigma)].sort_values("energy")
    fig = plt.figure(figsize=(11, 7.5))
    grid = fig.add_gridspec(2, len(marks), height_ratios=[1.1, 1])
    ax = fig.add_subplot(grid[0, :])
    col = f"fraction_{indicator}"
    ax.plot(lv["energy"], lv[col], "-", color=REGULAR, lw=1.2)
    ax.plot(lv["energy"], lv[col], ".", color=REGULAR, ms=3)
    picked = lv.set_index("energy").loc[list(marks), col]
    ax.plot(picked.index, picked.values, "o", color="gold", mec="k", ms=7, zorder=3)
    _critical_lines(ax, pend)
    ax.set_xlabel(r"$\mathcal{H}_0$")
    ax.set_ylabel(rf"chaotic fraction $\mathcal{{C}}$ (by ${indicator}^n_L$)")
    ax.set_ylim(0, max(0.05, float(lv[col].max()) * 1.1))
    for k, (energy, cr) in enumerate(zip(marks, sections)):
        sx = fig.add_subplot(grid[1, k])
        plot_section(sx, cr, s=0.5, color="0.2")
        _boundary(sx, pend, energy)
        sx.set_title(rf"$\mathcal{{H}}_0 = {energy:g}$: $\mathcal{{C}} = {picked.loc[energy]:.3f}$", fontsize=10)
    fig.tight_layout()
    return fig, picked


def fig7_fits(levels, pend, indicator="S"):
    """Figure 7 A-B: exponential (red) and linear (black) fits of the growth (H1 to the first index-1
    saddle) and of the decay (above H4) of the chaotic fraction.  Returns the figure and the fits."""
    from .fits import decay_window, fit_exponential, fit_linear, growth_window

    plt = _plt()
    lv = levels[(levels["alpha"] == pend.alpha) & (levels["sigma"] == pend.sigma)].sort_values("energy")
    col = f"fraction_{indicator}"
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    rows = []
    for ax, (label, window, kind) in zip(axes, (("A) growth", growth_window(pend), "exp_growth"),
                                               ("B) decay", decay_window(pend), "exp_decay"))):
        part = lv[(lv["energy"] > window[0]) & (lv["energy"] < window[1])]
        x, y = part["energy"].to_numpy(), part[col].to_numpy()
        ax.plot(x, y, ".", color=REGULAR, ms=5, label="data")
        xx = np.linspace(x.min(), x.max(), 300)
        for fit, colour in ((fit_exponential(x, y, kind), "red"), (fit_linear(x, y), "k")):
            if np.isfinite(fit.A) and np.isfinite(fit.r2):
                ax.plot(xx, fit(xx), color=colour, lw=1.5, label=f"{fit.formula()}, $R^2$ = {fit.r2:.4f}")
            else:
                ax.plot([], [], color=colour, label=f"{fit.kind}: no fit (fraction {y.min():g}..{y.max():g})")
            rows.append({"regime": label[3:], "model": fit.kind, "A (or M)": fit.A, "B (or N)": fit.B,
                         "R2": fit.r2, "levels": fit.n})
        ax.set_xlabel(r"$\mathcal{H}_0$")
        ax.set_ylabel(rf"$\mathcal{{C}}$ (by ${indicator}^n_L$)")
        ax.set_title(f"{label}: alpha={pend.alpha:g}, sigma={pend.sigma:g}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, pd.DataFrame(rows)


def validation_map(pend, energy, classified, sali_table, indicators=("D", "S"), crossings=None):
    """Where each LD mode's indicators disagree with SALI over the section (Validation chapter).

    One panel per (mode, indicator): the points coloured by SALI (orange chaotic, blue regular),
    circled in red where the indicator says chaotic and SALI regular, in black where the indicator
    says regular and SALI chaotic.  ``classified``: mode -> :func:`ldpend.classify` result, as
    returned by :func:`ldpend.validation.compare_with_sali`.
    """
    plt = _plt()
    modes = list(classified)
    fig, axes = plt.subplots(len(modes), len(indicators), figsize=(5.2 * len(indicators), 4.2 * len(modes)),
                             squeeze=False)
    truth = np.asarray(sali_table["chaotic"], dtype=bool)
    th = np.asarray(sali_table["theta1"])
    p1 = np.asarray(sali_table["p1"])
    for r, mode in enumerate(modes):
        tab = classified[mode].table
        for c, name in enumerate(indicators):
            ax = axes[r, c]
            if crossings is not None:
                plot_section(ax, crossings)
            ax.scatter(th[~truth], p1[~truth], s=6, color=REGULAR, linewidths=0, label="regular by SALI")
            ax.scatter(th[truth], p1[truth], s=6, color=CHAOTIC, linewidths=0, label="chaotic by SALI")
            flags = tab[f"chaotic_{name}"].to_numpy(dtype=object)
            cha = np.array([f is True for f in flags])
            reg = np.array([f is False for f in flags])
            fc = cha & ~truth
            fr = reg & truth
            ax.scatter(th[fc], p1[fc], s=30, facecolor="none", edgecolor="red", lw=1.2,
                       label=f"{name} chaotic, SALI regular ({int(fc.sum())})")
            ax.scatter(th[fr], p1[fr], s=30, facecolor="none", edgecolor="black", lw=1.2,
                       label=f"{name} regular, SALI chaotic ({int(fr.sum())})")
            _boundary(ax, pend, energy)
            ax.set_title(f"{name}, {mode} mode: agreement {np.mean((cha & truth) | (reg & ~truth)):.3f}")
            ax.set_xlabel(r"$\theta_1$")
            ax.set_ylabel(r"$p_1$")
            ax.legend(loc="upper right", fontsize=7, markerscale=2)
    fig.tight_layout()
    return fig


def compare_fraction_curves(curves, pend, indicator="S", x="energy"):
    """Chaotic fraction against energy of one (alpha, sigma) from several stored sweeps.

    ``curves``: label -> levels table (:func:`ldpend.sweep.read_levels`).  Each curve is drawn
    with a band of two binomial standard errors, sqrt(f (1 - f) / n).  Returns the figure and a
    table of the levels common to all curves with each fraction and its standard error.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 4.2))
    col = f"fraction_{indicator}"
    merged = None
    for k, (label, levels) in enumerate(curves.items()):
        lv = levels[(levels["alpha"] == pend.alpha) & (levels["sigma"] == pend.sigma)].sort_values(x)
        f = lv[col].to_numpy()
        se = np.sqrt(f * (1 - f) / lv["n_points"].to_numpy())
        color = f"C{k}"
        ax.fill_between(lv[x], f - 2 * se, f + 2 * se, color=color, alpha=0.2, lw=0)
        ax.plot(lv[x], f, "-", color=color, lw=1.2, label=label)
        part = pd.DataFrame({x: lv[x].round(6).to_numpy(), f"{label}": f, f"se {label}": se})
        merged = part if merged is None else merged.merge(part, on=x)
    _critical_lines(ax, pend)
    ax.set_xlabel(r"$\mathcal{H}_0$")
    ax.set_ylabel(rf"chaotic fraction by ${indicator}^n_L$")
    ax.set_ylim(0, 1.02)
    ax.legend(loc="upper right", fontsize=9)
    fig.tight_layout()
    return fig, merged.set_index(x)


def _draw_max_map(ax, table, indicator):
    """One panel of Figure 5 on ``ax``: the table's maxima on the (alpha, sigma) grid; returns the image."""
    alphas = sorted(table["alpha"].unique())
    sigmas = sorted(table["sigma"].unique())
    grid = np.full((len(sigmas), len(alphas)), np.nan)
    for r in table.itertuples():
        grid[sigmas.index(r.sigma), alphas.index(r.alpha)] = r.max_fraction
    im = ax.imshow(grid, origin="lower", cmap="viridis", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(sigmas)):
        for j in range(len(alphas)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center",
                        color="white" if grid[i, j] < 0.6 else "black", fontsize=9)
    ax.set_xticks(range(len(alphas)), [f"$2^{{{int(round(np.log2(a)))}}}$" for a in alphas])
    ax.set_yticks(range(len(sigmas)), [f"$2^{{{int(round(np.log2(s)))}}}$" for s in sigmas])
    ax.set_xlabel(r"$\alpha = l_1 / l_2$")
    ax.set_ylabel(r"$\sigma = m_1 / m_2$")
    ax.set_title(rf"${indicator}^n_L$")
    return im


def max_chaos_map(levels, indicator="S", two_peaked_only=False):
    """Figure 5: the maximum chaotic fraction over energy for each stored (alpha, sigma), as a map.

    ``levels``: level summaries (:func:`ldpend.sweep.read_levels`) of a sweep over (alpha, sigma).
    With ``two_peaked_only``, levels whose histogram of the indicator has a single peak (decided
    whole by the single-peak rule) are left out of the maximum.  Returns the figure and a table
    with one row per pair: the maximum fraction, the energy where it is attained, the levels used.
    """
    from .claims import chaos_maxima

    plt = _plt()
    table = chaos_maxima(levels, indicator, two_peaked_only)
    n_alpha, n_sigma = table["alpha"].nunique(), table["sigma"].nunique()
    fig, ax = plt.subplots(figsize=(1.3 * n_alpha + 2.5, 1.0 * n_sigma + 1.8))
    im = _draw_max_map(ax, table, indicator)
    fig.colorbar(im, ax=ax, label=rf"max chaotic fraction by ${indicator}^n_L$")
    fig.tight_layout()
    return fig, table


def max_chaos_maps(levels, indicators=("D", "S"), two_peaked_only=False):
    """Figure 5 for several indicators side by side, one panel each, on one colour scale.

    The panels are :func:`max_chaos_map`'s, each indicator's maxima taken over its own levels (with
    ``two_peaked_only``, over the levels where its own histogram has two peaks).  Returns the
    figure and one table for all panels: :func:`max_chaos_map`'s columns and ``indicator``.
    """
    from .claims import chaos_maxima

    plt = _plt()
    indicators = list(indicators)
    if not indicators:
        raise ValueError("indicators is empty: give at least one of D, R, C, S")
    tables = [chaos_maxima(levels, x, two_peaked_only).assign(indicator=x) for x in indicators]
    n_alpha, n_sigma = tables[0]["alpha"].nunique(), tables[0]["sigma"].nunique()
    fig, axes = plt.subplots(1, len(indicators), figsize=(len(indicators) * (0.75 * n_alpha + 0.9) + 1.0,
                                                          0.7 * n_sigma + 1.4), squeeze=False, layout="constrained")
    for ax, table, x in zip(axes[0], tables, indicators):
        im = _draw_max_map(ax, table, x)
    fig.colorbar(im, ax=list(axes[0]), label="max chaotic fraction")
    return fig, pd.concat(tables, ignore_index=True)


def fraction_curves_by_sigma(levels, alpha=1.0, indicator="S"):
    r"""The chaotic fraction against energy for one length ratio and every stored mass ratio.

    The critical energies differ from one sigma to the next, so the energy axis is split where
    the paper's grid changes: the left panel shows the levels in [H1, H4) against the normalised
    energy (H0 - H1) / (H4 - H1) (the paper's 40 uniform levels), the right panel those at and above
    H4 against H0 - H4 (the paper's unit steps).  When the table has the modality column, the
    curves join the two-peaked levels and crosses mark, unjoined, the levels whose histogram has a
    single peak (decided whole, 0 or 1, they would otherwise draw spikes).  ``levels``: level summaries
    (:func:`ldpend.sweep.read_levels`).  Returns the figure and a table with one row per sigma:
    the number of levels, the maximum fraction, the energy where it is attained and its distance
    above H4, the same maximum over the levels whose histogram has two peaks (when the table
    has the modality column; single-peaked levels are decided whole by the single-peak rule),
    and the fractions at the levels nearest to H4 and to H4 + 50, H4 + 100.
    """
    plt = _plt()
    col = f"fraction_{indicator}"
    modality = f"modality_{indicator}"
    lv = levels[levels["alpha"] == alpha]
    sigmas = sorted(lv["sigma"].unique())
    if not sigmas:
        raise ValueError(f"no stored levels with alpha = {alpha!r}")
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True, gridspec_kw={"width_ratios": [1, 2]})
    cmap = plt.get_cmap("viridis")
    rows = []
    for k, sigma in enumerate(sigmas):
        part = lv[lv["sigma"] == sigma].sort_values("energy")
        h1, _, _, h4 = DoublePendulum(alpha, sigma).critical_energies()
        e = part["energy"].to_numpy()
        f = part[col].to_numpy()
        color = cmap(k / max(1, len(sigmas) - 1))
        label = rf"$\sigma = 2^{{{int(round(np.log2(sigma)))}}}$"
        below = e < h4
        # the curve joins the levels not decided whole by the single-peak rule (all, without modality)
        keep = part[modality].to_numpy() != 1 if modality in part else np.ones(e.size, dtype=bool)
        ax0.plot((e[below & keep] - h1) / (h4 - h1), f[below & keep], "-", color=color, lw=1.2, label=label)
        ax1.plot(e[~below & keep] - h4, f[~below & keep], "-", color=color, lw=1.2, label=label)
        i = int(np.argmax(f))
        row = {"sigma": sigma, "levels": len(part), "max_fraction": f[i], "energy_at_max": e[i],
               "above_H4_at_max": e[i] - h4}
        if modality in part:
            one = part[modality].to_numpy() == 1  # levels decided whole by the single-peak rule
            ax0.plot((e[below & one] - h1) / (h4 - h1), f[below & one], "x", color=color, ms=5)
            ax1.plot(e[~below & one] - h4, f[~below & one], "x", color=color, ms=5)
            two = part[modality].to_numpy() == 2
            j = int(np.argmax(np.where(two, f, -np.inf))) if two.any() else None
            row["max_fraction_two_peaked"] = f[j] if j is not None else np.nan
            row["energy_at_max_two_peaked"] = e[j] if j is not None else np.nan
        for d in (0, 50, 100):
            j = int(np.argmin(np.abs(e - (h4 + d))))
            row[f"fraction_at_H4+{d}"] = f[j] if abs(e[j] - (h4 + d)) <= 1.0 else np.nan
        rows.append(row)
    ax0.set_xlabel(r"$(\mathcal{H}_0 - \mathcal{H}_1) / (\mathcal{H}_4 - \mathcal{H}_1)$")
    ax1.set_xlabel(r"$\mathcal{H}_0 - \mathcal{H}_4$")
    ax0.set_ylabel(rf"chaotic fraction by ${indicator}^n_L$")
    ax0.set_ylim(0, 1.02)
    ax0.set_title(r"below the maximum $\mathcal{H}_4$", fontsize=10)
    ax1.set_title(rf"above $\mathcal{{H}}_4$ ($\alpha = {alpha:g}$)", fontsize=10)
    ax1.legend(loc="upper right", fontsize=9, ncol=2)
    fig.tight_layout()
    return fig, pd.DataFrame(rows)


def relative_differences_by_sali(points, spacing, deltas=(1e-2, 1e-3), indicators=INDICATORS):
    r"""Histograms of each point's relative LD difference (:func:`ldpend.threshold.relative_differences`),
    SALI-chaotic and SALI-regular points apart, with the critical values ``deltas`` of the single-peak rule.

    ``points``: rows of a sweep with SALI labels (:func:`ldpend.sweep.read_points`; columns
    ``chaotic_SALI``, ``SALI_status``); each level is scaled by its own median LD.  Returns the
    figure and a table per indicator and critical value: the share of SALI-chaotic points at or
    below it (``chaotic_below``) and of SALI-regular points above it (``regular_above``), and each
    class's median :math:`\log_{10}\delta` (``chaotic_median``, ``regular_median``; the same on
    every critical value's row).
    """
    from .threshold import relative_differences

    plt = _plt()
    key = ["alpha", "sigma", "energy"]
    rel = pd.concat([relative_differences(part, spacing) for _, part in points.groupby(key, sort=True)])
    rel = rel.loc[points.index]
    ok = (points["SALI_status"] == 0).to_numpy() & (points["status"] == 0).to_numpy()
    chaotic = points["chaotic_SALI"].astype("boolean").fillna(False).to_numpy(dtype=bool)
    fig, axes = plt.subplots(1, len(indicators), figsize=(3.2 * len(indicators), 3.0), sharey=True)
    rows = []
    with np.errstate(divide="ignore"):
        for ax, x in zip(np.atleast_1d(axes), indicators):
            v = np.log10(rel[x].to_numpy(dtype=float))
            fin = np.isfinite(v) & ok
            bins = np.linspace(np.min(v[fin]), np.max(v[fin]), 41)
            ax.hist(v[fin & chaotic], bins=bins, color="tab:red", alpha=0.6, label="chaotic (SALI)")
            ax.hist(v[fin & ~chaotic], bins=bins, color="tab:blue", alpha=0.6, label="regular (SALI)")
            medians = {"chaotic_median": float(np.median(v[ok & chaotic])),
                       "regular_median": float(np.median(v[ok & ~chaotic]))}
            for d, style in zip(deltas, ("--", ":", "-.")):
                ax.axvline(np.log10(d), color="k", ls=style, lw=1, label=rf"$\delta = 10^{{{np.log10(d):.0f}}}$")
                rows.append({"indicator": x, "delta": d,
                             "chaotic_below": float(np.mean(v[ok & chaotic] <= np.log10(d))),
                             "regular_above": float(np.mean(v[ok & ~chaotic] > np.log10(d))), **medians})
            ax.set_xlabel(rf"$\log_{{10}}\,\delta$ of ${x}$")
    np.atleast_1d(axes)[0].set_ylabel("points")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    return fig, pd.DataFrame(rows)
