"""overlap_jax.report's figures on toy run sets: what each panel says about the seeds it draws."""

from __future__ import annotations

import numpy as np
import pandas as pd

from overlap_jax import report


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
