"""overlap_jax.report's figures on toy run sets: the seeds each panel states, one style per method
where methods outnumber the colours, legends and tick labels that cover nothing."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.colors import to_rgba

from overlap_jax.tools import report


def toy_curves(methods: dict[str, int], env: str = "cartpole", updates: int = 30) -> pd.DataFrame:
    """Per-update curves of ``methods`` (name -> seeds), one run directory per method."""
    rng = np.random.default_rng(0)
    rows = [{"env": env, "method": m, "run": f"run{i}", "row": r, "update": u, "env_steps": 1000 * u,
             **{k: float(rng.random()) for k in (*report.TRUST_METRICS, "return_det")}}
            for i, (m, seeds) in enumerate(methods.items()) for r in range(seeds) for u in range(updates)]
    return pd.DataFrame(rows)


def test_panel_titles_state_the_seed_range():
    fig = report.plot_trust_region(toy_curves({"ppo": 8, "bppo": 16}), smooth=1)
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible() and ax.get_title()]
    assert titles and all(", 8-16 seeds: " in t for t in titles)
    fig = report.plot_eval_curves(toy_curves({"ppo": 3, "bppo": 3}))
    assert fig.axes[0].get_title().endswith(", 3 seeds")


ALGOS = ("bppo", "bppo_bc", "bppo_kl", "btrpo", "ppo", "ppo_chi2", "ppo_bc", "ppo_js", "ppo_jeffreys", "ppo_kl",
         "ppo_reverse_kl", "trpo_kl", "wpo")
MANY = [f"{a} (ent_coef={e})" for a in ALGOS for e in ("0", "0.01")]  # the classic suite's 26 > 10 colours


def _style(line) -> tuple:
    return tuple(np.round(to_rgba(line.get_color()), 4)), line.get_linestyle(), line.get_marker()


def test_more_methods_than_colours_get_unique_styles():
    assert len(MANY) > len(report.pyplot().get_cmap(report.PALETTE).colors)
    fig = report.plot_trust_region(toy_curves({m: 2 for m in MANY}), smooth=1)
    for ax in (a for a in fig.axes if a.get_visible()):
        styles = [_style(ln) for ln in ax.get_lines()]
        assert len(styles) == len(MANY) and len(set(styles)) == len(MANY), ax.get_title()
        assert all(s[2] not in ("None", "", None) for s in styles)  # a marker on every line
        # lines of two algos never share colour and marker: the line style alone tells variants apart
        assert len({(c, mk) for c, _, mk in styles}) == len(ALGOS)
    # an algo's variants share colour and marker and differ by line style
    st = report.method_styles(MANY)
    assert st["bppo (ent_coef=0)"]["color"] == st["bppo (ent_coef=0.01)"]["color"]
    assert st["bppo (ent_coef=0)"]["ls"] != st["bppo (ent_coef=0.01)"]["ls"]
    # 70 algos of one variant each, or one algo with 9 variants: still no style twice
    for methods in ([f"algo{i}" for i in range(70)], [f"a (k={i})" for i in range(9)]):
        st = report.method_styles(methods)
        assert len({(s["color"], s["ls"], s["marker"]) for s in st.values()}) == len(methods)


def _boxes(fig):
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    return r, [ax.get_tightbbox(r) for ax in fig.axes if ax.get_visible()]


def test_legend_covers_no_panel_title_or_tick_label():
    """The 26-method legend of a one-panel figure (cartpole_200k's eval curves) and of the
    performance profiles sits below every panel, its title and its tick labels."""
    one = report.plot_eval_curves(toy_curves({m: 2 for m in MANY}))
    taus = np.linspace(0, 1, 21)
    prof = report.plot_profiles(taus, {m: 1 - taus for m in MANY}, {m: (1 - taus, 1 - taus) for m in MANY})
    for fig in (one, prof):
        r, boxes = _boxes(fig)
        legend = fig.legends[0].get_window_extent(r)
        assert all(not legend.overlaps(b) for b in boxes)


def test_aggregate_panels_tick_labels_apart():
    """Four panels side by side: no tick label of one meets another's (rliable's plot wrote
    "0.96" into "0.64" at the panels' shared edge on data like these)."""
    rng = np.random.default_rng(1)
    for _ in range(4):
        base = np.array([0.75, 0.85, 0.78, 0.22])
        point = {m: base + rng.normal(0, 0.04, 4) for m in MANY}
        interval = {m: np.stack([p - rng.uniform(0.03, 0.12, 4), p + rng.uniform(0.03, 0.12, 4)])
                    for m, p in point.items()}
        fig = report.plot_aggregates(point, interval)
        r, _ = _boxes(fig)
        labels = [t.get_window_extent(r) for ax in fig.axes for t in ax.get_xticklabels()  # those drawn
                  if t.get_text() and min(ax.get_xlim()) <= t.get_position()[0] <= max(ax.get_xlim())]
        assert len(labels) >= 2 * len(report.AGGREGATE_NAMES)
        assert not any(a.overlaps(b) for i, a in enumerate(labels) for b in labels[i + 1:])
        assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == MANY  # every row named
        report.pyplot().close(fig)
