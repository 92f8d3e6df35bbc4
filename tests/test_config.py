"""Options declared once (issue 22, item 4): every option's type, default, allowed values,
static/traced/host, sweepability, back-compat default and help come from one declaration in
``overlap_jax/config.py``; validation, ``from_dict``, ``to_dict``, the sweepable sets and the
``--help`` listing are derived from them. Old run directories still load."""

from __future__ import annotations

import dataclasses
import json
import os

import pytest
import yaml

from overlap_jax import config, sweep, train

DATA = os.path.join(os.path.dirname(__file__), "data", "config_v0_1.yaml")
with open(DATA) as _f:
    V0_1 = yaml.safe_load(_f)


# ---- old run directories ------------------------------------------------------------------


@pytest.mark.parametrize("case", V0_1, ids=[c["name"] for c in V0_1])
def test_old_run_directory_reads_back(case, tmp_path):
    """config.yaml / config.json written before the options were declared once give the Config
    that ``config.load`` gives today for the same overrides."""
    want = config.load(case["overrides"])
    if "program_index" in case:
        want = sweep.programs(want)[case["program_index"]]
    d = str(tmp_path / "run")
    os.makedirs(d)
    with open(os.path.join(d, "config.yaml"), "w") as f:
        yaml.safe_dump(case["config_yaml"], f, sort_keys=False)
    with open(os.path.join(d, "config.json"), "w") as f:
        json.dump(case["config_json"], f)
    got = train.read_run_config(d)
    assert got == dataclasses.replace(want, run_dir=d, overrides=got.overrides)
    assert got.overrides == tuple(case["config_yaml"].get("overrides") or ())
    # the static and traced values those files were written with, field for field
    assert json.loads(json.dumps(dataclasses.asdict(got.static))) == case["config_json"]["static"]
    assert config.to_dict(got)["hyper"] == case["config_json"]["hyper"]
    saved = config.from_saved(case["config_yaml"], case["config_json"].get("program"))
    assert saved == dataclasses.replace(want, overrides=saved.overrides)
