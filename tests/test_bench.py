"""The throughput benchmark on tiny configs (CPU): every measurement times real work, returns
positive finite numbers, ratios come from the measured numbers and the table renders.

The ceiling and our trainer run on gymnax CartPole (compiles in seconds); brax PPO needs a Brax
env, so the peer runs on inverted_pendulum with 4 envs and 8-unit networks, on Brax's spring
backend: the harness does not depend on the backend, and spring compiles in about half MJX's time
on CPU (MJX itself is covered by test_envs and test_checkpoint).

The tests that compile training programs or run brax are marked ``slow`` (the quick tier,
``-m "not slow"``, leaves them out); the pure pieces run in both tiers."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.core import networks
from overlap_jax.tools import bench

import conftest
from conftest import experiment, load

TINY_NET = tuple(conftest.TINY_NET)
CARTPOLE = ("env=cartpole", "num_envs=4", "num_steps=16", "minibatches=2", "epochs=1",
            "total_steps=4096", *TINY_NET)
PENDULUM = ("env.backend=spring", "num_envs=4", "num_steps=8", "minibatches=1", "epochs=1", *TINY_NET)


def positive_finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


@pytest.fixture(scope="module")
def measured():
    cfg = load(*CARTPOLE, "algo=ppo")
    ceil = bench.ceiling(cfg, repeats=2)
    one = bench.ours(cfg, 1, algo="ppo", updates=2)
    two = bench.ours(cfg, 2, algo="ppo", updates=2)
    return cfg, ceil, one, two


@pytest.fixture(scope="module")
def peer_result():
    cfg = bench.load_config("inverted_pendulum", PENDULUM)
    return cfg, bench.peer(cfg, steps=384)  # 6 updates an epoch: the parity test's compiled epoch


def test_bench_times_training_without_evaluation():
    """Brax runs with run_evals=False; ours matches with eval_every=0 unless overridden."""
    assert bench.load_config("cartpole").static.eval_interval == 0
    assert bench.load_config("cartpole", ["eval_every=5"]).static.eval_interval == 5


@pytest.mark.slow
def test_ceiling_times_real_steps(measured):
    cfg, ceil, _, _ = measured
    s = cfg.static
    assert ceil["env_steps"] == 2 * s.num_envs * s.num_steps
    for k in ("env_steps_per_sec", "time_s", "compile_time_s"):
        assert positive_finite(ceil[k]), k
    assert ceil["env_steps_per_sec"] == pytest.approx(ceil["env_steps"] / ceil["time_s"])
    assert math.isfinite(ceil["reward_sum_last"])  # CartPole: +1 per step, so > 0
    assert ceil["reward_sum_last"] > 0
    assert ceil["peak_bytes"] is None or ceil["peak_bytes"] > 0
    assert ceil["program_bytes"] is None or ceil["program_bytes"] > 0


@pytest.mark.slow
def test_ours_one_and_two_seeds(measured):
    cfg, _, one, two = measured
    for r, n in ((one, 1), (two, 2)):
        assert r["seeds"] == n and r["algo"] == "ppo"
        assert r["env_steps"] == r["updates"] * cfg.static.batch_size * n
        for k in ("env_steps_per_sec", "env_steps_per_sec_per_seed", "time_s", "compile_time_s"):
            assert positive_finite(r[k]), (n, k)
        assert r["env_steps_per_sec"] == pytest.approx(r["env_steps"] / r["time_s"])
        assert r["metrics_finite"]
        assert len(r["episode_return_last"]) == n
    if jax.devices()[0].platform == "cpu":
        assert one["peak_bytes"] is None


@pytest.mark.slow
def test_peer_brax_ppo(peer_result):
    cfg, p = peer_result
    kw = p["kwargs"]
    # ours num_steps = unroll_length * batch_size * num_minibatches / num_envs
    assert kw["unroll_length"] * kw["batch_size"] * kw["num_minibatches"] == cfg.static.batch_size
    assert kw["num_envs"] == cfg.static.num_envs
    assert kw["num_updates_per_batch"] == cfg.static.epochs
    assert kw["network"]["policy_hidden_layer_sizes"] == [8]
    assert p["env_steps"] > 0 and p["env_steps"] % cfg.static.batch_size == 0
    for k in ("env_steps_per_sec", "time_s", "brax_training_sps"):
        assert positive_finite(p[k]), k
    assert p["compile_time_s"] >= 0
    assert p["env_steps_per_sec"] == pytest.approx(p["env_steps"] / p["time_s"])
    # the timed epoch was not compiled again: brax's own timing of it agrees with ours
    assert p["brax_training_sps"] >= 0.5 * p["env_steps_per_sec"]


@pytest.mark.slow
def test_ratios_and_table(measured, peer_result, tmp_path):
    _, ceil, one, two = measured
    _, p = peer_result
    env_result = {"ceiling": ceil, "peer": p, "ours": {"ppo": {"1": one, "2": two}}, "errors": {}}
    rat = bench.ratios(env_result)["ppo"]
    assert rat["ours_vs_brax"] == pytest.approx(one["env_steps_per_sec"] / p["env_steps_per_sec"])
    assert rat["ours_vs_ceiling"] == pytest.approx(one["env_steps_per_sec"] / ceil["env_steps_per_sec"])
    assert rat["nseed_vs_1seed"] == pytest.approx(two["env_steps_per_sec"] / one["env_steps_per_sec"])
    assert all(positive_finite(v) for v in rat.values())
    env_result["ratios"] = bench.ratios(env_result)

    results = {"meta": bench.metadata([]), "envs": {"tiny": env_result}}
    md = bench.render_markdown(results)
    lines = md.splitlines()
    header = next(line for line in lines if line.startswith("| env"))
    assert [c.strip() for c in header.strip("|").split("|")] == list(bench.TABLE_COLUMNS)
    rows = [line for line in lines if line.startswith("| tiny")]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert len(cells) == len(bench.TABLE_COLUMNS)
    col = dict(zip(bench.TABLE_COLUMNS, cells))
    assert col["algo"] == "ppo" and col["seeds"] == "2"
    assert col["ours/brax"] == f"{rat['ours_vs_brax']:.2f}"
    assert col["N-seed/1-seed"] == f"{rat['nseed_vs_1seed']:.2f}"
    assert results["meta"]["versions"]["jax"] == jax.__version__
    assert results["meta"]["date"] and results["meta"]["device"]

    path = tmp_path / "bench.json"
    bench.write_json(results, str(path))
    back = json.loads(path.read_text())
    assert back["envs"]["tiny"]["ratios"]["ppo"]["ours_vs_brax"] == pytest.approx(rat["ours_vs_brax"])


def test_ratios_missing_sides_are_none():
    r = bench.ratios({"ceiling": None, "peer": None,
                      "ours": {"bppo": {"1": {"env_steps_per_sec": 10.0}}}})
    assert r == {"bppo": {"ours_vs_brax": None, "ours_vs_ceiling": None, "nseed_vs_1seed": None}}
    md = bench.render_markdown({"meta": {}, "envs": {"x": {"ours": {"bppo": {}}, "errors": {"brax ppo": "boom"}}}})
    assert "| x | bppo |" in md and "boom" in md


def test_compile_failure_stays_with_its_program():
    """One program failing to compile is recorded on its prep (raised when it is measured); the
    programs compiled beside it are unaffected."""
    class Lowered:
        def __init__(self, fail):
            self.fail = fail

        def compile(self):
            if self.fail:
                raise RuntimeError("no kernel for this shape")
            return "executable"

    good, bad = {"lowered": (Lowered(False), Lowered(False))}, {"lowered": (Lowered(False), Lowered(True))}
    bench.compile_prepared([good, bad])
    assert good["compiled"] == ("executable", "executable") and good["compile_error"] is None
    assert good["compile_concurrency"] == bad["compile_concurrency"] == 2
    assert bench._compiled(good) == ("executable", "executable")
    with pytest.raises(RuntimeError, match="no kernel"):
        bench._compiled(bad)


@pytest.mark.parametrize("env,unroll,batch", [
    ("humanoid", 10, 1024), ("ant", 5, 2048), ("halfcheetah", 20, 512), ("cheetah_run", 30, 1024),
])
def test_peer_layout_matches_brax_tuned_configs(env, unroll, batch):
    s = load(f"env={env}").static
    lay = bench.peer_layout(s)
    assert (lay["unroll_length"], lay["batch_size"]) == (unroll, batch)
    assert lay["num_minibatches"] == s.minibatches and lay["num_updates_per_batch"] == s.epochs


def test_peer_layout_follows_our_unroll_length():
    s = load("env=humanoid", "unroll_length=20").static
    lay = bench.peer_layout(s)
    assert (lay["unroll_length"], lay["batch_size"]) == (20, 512)


def test_peer_layout_falls_back_to_a_dividing_unroll():
    s = load("env=humanoid", "num_envs=8", "num_steps=16", "minibatches=2", "unroll_length=0").static
    lay = bench.peer_layout(s)  # 10 does not divide 16: largest fitting unroll <= 10 is 8
    assert lay["unroll_length"] == 8 and lay["unroll_length_preferred"] == 10
    assert lay["unroll_length"] * lay["batch_size"] * lay["num_minibatches"] == s.batch_size


def test_device_put_replicated_shim_is_scoped():
    had = hasattr(jax, "device_put_replicated")
    with bench.device_put_replicated_shim():
        x = jax.device_put_replicated({"a": jax.numpy.arange(3.0)}, jax.local_devices()[:1])
        assert x["a"].shape == (1, 3)
    assert hasattr(jax, "device_put_replicated") == had


def test_cli_args_and_override_guard():
    a = bench.parse_args(["--envs", "ant,humanoid", "--override", "num_envs=8", "--override",
                          "num_steps=16", "--skip-peer", "--algos", "bppo"])
    assert a.envs == ["ant", "humanoid"] and a.override == ["num_envs=8", "num_steps=16"]
    assert a.skip_peer and a.algos == ["bppo"] and a.seeds == 9 and a.updates == 5
    assert a.out == "bench_results.json"
    with pytest.raises(bench.ConfigError):
        bench.load_config("cartpole", ["algo=ppo"])


# ---- learning parity (python -m overlap_jax.parity) -------------------------------------------


def test_parity_schedule_and_compare():
    from overlap_jax.tools import parity

    cfg = load("env=cartpole", "num_envs=4", "num_steps=16")  # batch 64
    assert parity.schedule(cfg, 1000, 3) == (6, 18)  # ceil(1000 / 192) = 6 updates per block
    assert parity.schedule(cfg, 64, 4) == (1, 4)
    c = parity.compare([1.0, 3.0], [0.0, 0.0, 3.0])
    # by hand: means 2 and 1, sample variances 2 and 3, se = sqrt(2/2 + 3/3) = sqrt(2)
    assert c["mean_a"] == 2.0 and c["mean_b"] == 1.0 and c["diff"] == 1.0
    assert c["std_a"] == pytest.approx(math.sqrt(2)) and c["std_b"] == pytest.approx(math.sqrt(3))
    assert c["welch_t"] == pytest.approx(1 / math.sqrt(2))
    one = parity.compare([5.0], [2.0, 4.0])  # one seed: no std, no t (and no NaN in the JSON)
    assert one["std_a"] is None and one["welch_t"] is None and one["diff"] == 2.0


def test_parity_block_means_skip_missing_entries():
    """[seeds, updates] -> [evals][seeds] block means; NaN (no episode ended) left out, an
    all-NaN block stays NaN."""
    from overlap_jax.tools import parity

    x = np.array([[1.0, 2.0, np.nan, 4.0, np.nan, np.nan], [0.0, 0.0, 0.0, np.nan, np.nan, np.nan]])
    got = np.array(parity._block_means(x, 3))
    assert got.shape == (2, 2) and got[0].tolist() == [1.5, 0.0] and got[1, 0] == 4.0 and np.isnan(got[1, 1])


def test_parity_refuses_non_brax_env_before_compiling(capsys):
    from overlap_jax.tools import parity

    assert parity.main(["--env", "cartpole", "--steps", "1000"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "needs a brax or playground env" in err


@pytest.mark.slow
def test_parity_tiny_runs_both_on_equal_steps(tmp_path, capsys):
    """Brax PPO and ours on inverted_pendulum (spring), 2 evaluations, 1 seed each: both evaluate at
    the same env steps, with finite returns on the env's scale (1 per step alive)."""
    from overlap_jax.tools import parity

    out = tmp_path / "parity.json"
    argv = ["--env", "inverted_pendulum", "--steps", "384", "--seeds", "1", "--evals", "2",
            "--eval-episodes", "2", "--out", str(out)] + [f"--override={o}" for o in PENDULUM]
    assert parity.main(argv) == 0
    res = json.loads(out.read_text())
    assert res["ours"]["steps"] == res["brax"]["steps"] == [192, 384]  # 6 updates of 32 per block
    for side in ("ours", "brax"):
        r = res[side]["returns"]
        assert len(r) == 2 and all(len(x) == 1 for x in r)
        assert all(1.0 <= v <= 1000.0 for x in r for v in x), r
    assert res["final"]["diff"] == pytest.approx(res["ours"]["returns"][-1][0] - res["brax"]["returns"][-1][0])
    # per-block diagnostics: [evals][seeds]; the pendulum's evaluation episodes last as long as
    # they return (1 per step alive), on both sides
    for side in ("ours", "brax"):
        d = res[side]["diagnostics"]
        assert np.allclose(d["eval_length"], res[side]["returns"]), (side, d)
        assert len(d["entropy"]) == 2 and np.isfinite(d["entropy"]).all()
    assert set(parity.DIAGNOSTICS) <= set(res["ours"]["diagnostics"])
    out = capsys.readouterr().out
    assert "| 384 |" in out and "entropy, ours | entropy, brax |" in out


def test_parity_merge_joins_brax_seeds_and_one_of_ours(tmp_path, capsys):
    """Brax seeds run as separate processes (--skip-ours --first-seed k) merge with one run of
    ours into the same table and Welch test as one run of both; mismatches refuse in one line."""
    from overlap_jax.tools import parity

    base = {"env": "humanoid", "evals": 2, "eval_episodes": 8, "algo": "ppo", "seeds": 2}
    brax = lambda rets: {"steps": [10, 20], "returns": rets, "seeds_done": len(rets[0]),  # noqa: E731
                         "time_s_per_seed": [1.0] * len(rets[0]), "kwargs": {},
                         "diagnostics": {"entropy": [[-x for x in row] for row in rets]}}
    parts = [dict(base, ours={"steps": [10, 20], "returns": [[1.0, 2.0], [3.0, 5.0]]}),
             dict(base, seeds=1, brax=brax([[0.0], [1.0]])), dict(base, seeds=1, brax=brax([[2.0], [3.0]]))]
    paths = []
    for i, p in enumerate(parts):
        paths.append(tmp_path / f"p{i}.json")
        paths[-1].write_text(json.dumps(p))
    out = tmp_path / "merged.json"
    assert parity.main(["--merge", *map(str, paths), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["brax"]["returns"] == [[0.0, 2.0], [1.0, 3.0]] and res["brax"]["seeds_done"] == 2
    assert res["brax"]["diagnostics"] == {"entropy": [[-0.0, -2.0], [-1.0, -3.0]]}
    assert res["final"] == parity.compare([3.0, 5.0], [1.0, 3.0]) and res["final"]["diff"] == 2.0
    assert "| 20 | 4.0 ± 1.4 | 2.0 ± 1.4 |" in capsys.readouterr().out
    paths[1].write_text(json.dumps(dict(base, evals=3, brax=brax([[0.0], [1.0]]))))
    assert parity.main(["--merge", *map(str, paths), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "different evals" in err


@pytest.mark.slow
def test_compile_programs_script_times_four_programs(tmp_path):
    """experiments/compile_programs.py (the compile table in BENCHMARKS.md) on CartPole."""
    compile_programs = experiment("compile_programs")

    out = tmp_path / "c.json"
    sets = [a for o in TINY_NET for a in ("--set", o)]
    assert compile_programs.main(["--env", "cartpole", *sets, "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res["compile_s"]) == {"init", "chunk_with_eval", "chunk_snapshots", "eval_program"}
    assert all(positive_finite(v) for v in res["compile_s"].values())
    assert res["versions"]["jax"]


@pytest.mark.slow
def test_profile_phases_times_segment_sgd(tmp_path):
    """experiments/profile_phases.py feeds its SGD program what Trainer.update does: Segments
    under recompute_adv (a transition batch there fails to run), and times every phase."""
    profile_phases = experiment("profile_phases")

    out = tmp_path / "p.json"
    args = ["--env", "cartpole", "--seeds", "1", "--repeats", "1", "--phases", "collect,sgd,diag,update",
            "--out", str(out)]
    for o in ("num_envs=4", "num_steps=16", "minibatches=2", "unroll_length=8", "recompute_adv=true", *TINY_NET):
        args += ["--override", o]
    assert profile_phases.main(args) == 0
    rows = json.loads(out.read_text())["phases"]
    assert set(rows) == {"collect/1", "sgd/1", "diag/1", "update/1"}
    assert all(positive_finite(r["time_s"]) for r in rows.values())


def test_init_policy_stats_script():
    """experiments/init_policy_stats.py (BENCHMARKS' init-time policy statistics): orthogonal's
    0.01 output gain keeps the means near zero, lecun_uniform's does not; a state-independent std
    head starts at init_std under both."""
    stats = experiment("init_policy_stats").init_stats("mountain_car_continuous", seeds=2, n_obs=256)
    orth, lecun = stats["orthogonal"], stats["lecun_uniform"]
    assert orth["mean_abs_mu"] < 0.01 < 0.1 < lecun["mean_abs_mu"]
    std = 1.0 + networks.Actor.min_std  # the YAML's init_std plus the floor
    for r in (orth, lecun):
        assert r["std_min"] == pytest.approx(std, abs=1e-6) and r["std_max"] == pytest.approx(std, abs=1e-6)


def test_profile_trace_summary_by_phase():
    """experiments/profile_trace.py's summary on a hand-made trace: device time per phase (from
    the name stacks Trainer.update sets), busy time as the union of overlapping ops, idle time."""
    from types import SimpleNamespace as NS

    profile_trace = experiment("profile_trace")

    def ev(name, start, dur, scope):
        return NS(name=name, start_ns=start, duration_ns=dur, stats=[("tf_op", scope)])

    ops = NS(name="XLA Ops", events=[
        ev("fusion.1", 0, 4_000_000, "jit(step)/vmap(update)/collect/while/body"),
        ev("fusion.2", 2_000_000, 4_000_000, "jit(step)/vmap(update)/sgd/while/body"),  # overlaps
        ev("fusion.1", 10_000_000, 2_000_000, "jit(step)/vmap(update)/collect/while/body"),
        ev("copy.3", 12_000_000, 1_000_000, "jit(step)/vmap(update)/bookkeeping/select"),
    ])
    planes = [NS(name="/host:CPU", lines=[NS(name="python", events=[ev("x", 0, 99, "collect")])]),
              NS(name="/device:GPU:0", lines=[ops, NS(name="Stream #1", events=[ev("k", 0, 5, "sgd")])])]
    res = profile_trace.summarise(planes, updates=1)
    assert res["phase_ms_per_update"] == {"collect": 6.0, "sgd": 4.0, "bookkeeping": 1.0}
    assert res["per_update_ms"] == {"span": 13.0, "busy": 9.0, "idle": 4.0, "op_time_sum": 11.0}
    top = res["top_ops"][0]
    assert (top["op"], top["ms_per_update"], top["calls_per_update"]) == ("fusion.1", 6.0, 2)
    assert profile_trace.phase_of("a/prepare/b") == "prepare" and profile_trace.phase_of("eval") == "other"
    assert "error" in profile_trace.summarise(planes[:1], updates=1)
    assert res["ops_per_update_by_phase"] == {"collect": 2, "sgd": 1, "bookkeeping": 1}
    assert res["idle_ms_before_phase"] == {"collect": 4.0}  # 6-10 ms idle, then collect's fusion.1


def test_hlo_loops_counts_instructions_through_nested_loops():
    """experiments/hlo_loops.py: a compiled scan of 3 inside a fori_loop of 7 has a body that runs
    21 times per call; on a hand-written module, exact multiplicities (a condition runs once
    more than its body), launch counts and copy bytes, and a reduce's to_apply is not counted."""
    hlo_loops = experiment("hlo_loops")

    def f(x, w):
        def outer(i, c):
            inner = lambda y, _: (jnp.tanh(y @ w) + jnp.sum(y), None)  # noqa: E731
            return jax.lax.scan(inner, c, None, length=3)[0]
        return jax.lax.fori_loop(0, 7, outer, x)

    text = jax.jit(f).lower(jnp.ones((16, 16)), jnp.ones((16, 16))).compile().as_text()
    comps, entry = hlo_loops.computations(text)
    mult = hlo_loops.multiplicities(comps, entry)
    assert mult[entry] == 1 and 7 in mult.values() and 21 in mult.values(), mult
    # exact counts on a hand-written module: a loop of 4 around a loop of 3, a top-level reduce
    hand = """HloModule m

%add (a: f32[], b: f32[]) -> f32[] {
  %a = f32[] parameter(0)
  %b = f32[] parameter(1)
  ROOT %s = f32[] add(%a, %b)
}

%ib (p: f32[8]) -> f32[8] {
  %p = f32[8] parameter(0)
  ROOT %t = f32[8] tanh(%p)
}

%ic (p: f32[8]) -> pred[] {
  %p = f32[8] parameter(0)
  ROOT %c = pred[] constant(true)
}

%ob (q: f32[8]) -> f32[8] {
  %q = f32[8] parameter(0)
  %cp = f32[8] copy(%q)
  %z = f32[] constant(0)
  %r = f32[] reduce(%cp, %z), dimensions={0}, to_apply=%add
  ROOT %w = f32[8] while(%cp), condition=%ic, body=%ib, backend_config={"known_trip_count":{"n":"3"}}
}

%oc (q: f32[8]) -> pred[] {
  %q = f32[8] parameter(0)
  ROOT %c = pred[] constant(true)
}

ENTRY %main (x: f32[8]) -> f32[8] {
  %x = f32[8] parameter(0)
  ROOT %w = f32[8] while(%x), condition=%oc, body=%ob, backend_config={"known_trip_count":{"n":"4"}}
}
"""
    comps, entry = hlo_loops.computations(hand)
    assert dict(hlo_loops.multiplicities(comps, entry)) == {"main": 1, "ob": 4, "oc": 5, "ib": 12, "ic": 16}
    res = hlo_loops.summarise(hand)
    assert res["launch_like_by_kind"] == {"tanh": 12, "copy": 4, "reduce": 4}
    assert res["copy_bytes_per_run"] == 4 * 8 * 4 and res["largest_copies"][0]["times"] == 4
    assert hlo_loops.shape_bytes("(f32[16,16], s32[])") == 16 * 16 * 4 + 4


def test_profile_trace_finds_phases_through_the_compiled_hlo():
    """GPU kernel events name their HLO instruction (``hlo_op``), not the name stack: the
    summary maps it back through the compiled module's metadata."""
    from types import SimpleNamespace as NS

    profile_trace = experiment("profile_trace")

    def f(x):
        with jax.named_scope("collect"):
            x = jax.lax.scan(lambda c, _: (jnp.sin(c) * 2.0 + 1.0, None), x, None, length=3)[0]
        with jax.named_scope("sgd"):
            return x @ x.T

    names = profile_trace.hlo_op_names(jax.jit(f).lower(jnp.ones((8, 8))).compile().as_text())
    phases = {profile_trace.phase_of(v) for v in names.values()}
    assert {"collect", "sgd"} <= phases
    sgd_op = next(k for k, v in names.items() if profile_trace.phase_of(v) == "sgd")
    ev = NS(name="kernel", start_ns=0, duration_ns=2_000_000, stats=[("hlo_op", sgd_op), ("tf_op", "XlaModule:")])
    plane = NS(name="/device:GPU:0", lines=[NS(name="Stream #14", events=[ev])])
    assert profile_trace.summarise([plane], 1, op_names=names)["phase_ms_per_update"] == {"sgd": 2.0}
    assert profile_trace.summarise([plane], 1)["phase_ms_per_update"] == {"other": 2.0}


def test_bench_times_the_clis_compiled_program(tmp_path):
    """One builder: ``bench.ours`` times the very executables the CLI runs for the same config
    (``program.build`` returns one Program per configuration, which keeps its compiled programs
    per row count), so a training run after the benchmark compiles nothing, and its first chunk
    gives the benchmark's numbers (same executable, same inputs)."""
    from overlap_jax.run import program, runs, train

    cfg = load(*CARTPOLE, "algo=ppo", "seeds=2", "updates_per_chunk=4", "eval_every=0")
    prep = bench.prepare_ours(cfg, 2, chunk=4)
    assert prep["program"] is program.build(cfg.static, program.chunk_size(cfg.static.num_updates, 4))
    bench.compile_prepared([prep])
    result = bench.ours(cfg, 2, updates=4, warmup=0, prepared=prep)
    timed = bench._compiled(prep)
    lines: list[str] = []
    train.run(cfg, str(tmp_path), log=lines.append, stop_after=4)
    assert not any("compiling" in x for x in lines), lines  # the CLI found bench's executables
    assert prep["program"].compiled(prep["keys"], prep["hyper"]) is timed
    m = runs.read_metrics(str(tmp_path))
    at4 = m[m["update"] == 4].sort_values("row")["episode_return"].to_numpy()
    np.testing.assert_allclose(at4, result["episode_return_last"], rtol=1e-6)
