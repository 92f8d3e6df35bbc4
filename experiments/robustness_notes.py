"""notes.md of experiments/robustness.py: what the study shows, written from its data.

Every number in notes.md is looked up in the study's cells (``robustness.cell_table`` of
scores.csv), its rows (scores.csv) or its programs' summary.json; every word that compares
("above", "overlap", "every", "more") is either chosen by the comparison it names or checked by
``claim``, which refuses to write a sentence the data contradict (``NotesError``: edit this file).
``python experiments/robustness.py --summarize`` writes it with the other outputs, where the
four CPU envs ran on both axes.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from typing import Sequence

import numpy as np
import pandas as pd

import robustness_plan as rob
from overlap_jax.run import config as config_lib
from overlap_jax.run import runs
from overlap_jax.tools import report

OVERLAP, BASELINES = ("bppo", "btrpo"), ("ppo", "trpo_kl")
PRACTICAL = 0.02  # IQMs closer than this fraction of the env's scale (best - random) are equal in practice
NAME = {"ppo": "PPO", "bppo": "BPPO", "btrpo": "BTRPO", "trpo_kl": "TRPO-KL", "trpo": "TRPO"}


class NotesError(RuntimeError):
    """A sentence of notes.md that the data no longer bear."""


def claim(ok: bool, sentence: str) -> str:
    """``sentence``, if the check it rests on holds; else ``NotesError``."""
    if not ok:
        raise NotesError(f"notes.md: the data do not bear {sentence!r}; edit experiments/robustness_notes.py")
    return sentence


def num(x: float) -> str:
    """3 significant digits; thousands with commas (summary.md's format)."""
    return rob._num(float(x))


def score(x: float) -> str:
    """A return: as ``num``, but one significant digit below 0.01 in absolute value, written out
    (MountainCarContinuous' do-nothing returns: -0.0003, not -0.000252 or -2.52e-04)."""
    x = float(x)
    if x == 0 or abs(x) >= 0.01 or not math.isfinite(x):
        return num(x)
    return f"{x:.{-math.floor(math.log10(abs(x)))}f}"


def lr(v: float) -> str:
    """An lr as 1e-4, 3e-3 (as the prose writes them); whole numbers (epochs, beta) plainly."""
    if v == int(v):
        return str(int(v))
    m, e = f"{v:.1e}".split("e")
    return f"{float(m):g}e{int(e)}"


@dataclasses.dataclass(frozen=True)
class Study:
    """The cells, rows and programs notes.md reads, with lookups into them."""

    cells: pd.DataFrame
    rows: pd.DataFrame
    progs: Sequence[rob.Program]

    def cell(self, env: str, axis: str, algo: str, value: float | None = None) -> pd.Series:
        c = self.cells
        m = (c["env"] == env) & (c["axis"] == axis) & (c["algo"] == algo)
        if value is not None:
            m &= np.isclose(c["value"], value)
        if m.sum() != 1:
            raise NotesError(f"notes.md: no single cell {env}/{axis}/{algo}/{value}")
        return c[m].iloc[0]

    def ref(self, env: str) -> pd.Series:
        return self.cell(env, "reference", "trpo")

    def axis(self, env: str, axis: str, values: Sequence[float] | None = None,
             algos: Sequence[str] = rob.SGD_ALGOS) -> pd.DataFrame:
        c = self.cells
        c = c[(c["env"] == env) & (c["axis"] == axis) & c["algo"].isin(algos)]
        return c if values is None else c[np.isclose(c["value"].to_numpy()[:, None], values).any(1)]

    def values(self, axis: str, env: str | None = None) -> list[float]:
        c = self.cells if env is None else self.cells[self.cells["env"] == env]
        return sorted(c.loc[c["axis"] == axis, "value"].unique())

    def scale(self, env: str) -> float:
        """best - random: the env's own scale (``rob.collapse_thresholds``)."""
        lo = rob.ENVS[env].random_score
        return (self.threshold(env) - lo) / rob.COLLAPSE_FRACTION

    def threshold(self, env: str) -> float:
        return float(self.cells.loc[self.cells["env"] == env, "threshold"].iloc[0])


# ---- phrases ----------------------------------------------------------------------------------


def ci(r: pd.Series) -> str:
    return f"{score(r['iqm'])} [{score(r['lo'])}, {score(r['hi'])}]"


def named(r: pd.Series) -> str:
    return f"{NAME[r['algo']]} {ci(r)}"


def below(r: pd.Series, lost: bool = False) -> str:
    """"k of n" seeds below the threshold (and how many of those were lost)."""
    text = f"{int(r['collapsed'])} of {int(r['rows'])}"
    return text + (f" below the threshold, {int(r['lost'])} of them lost" if lost else "")


def relation(a: pd.Series, b: pd.Series) -> int:
    """+1: a's CI wholly above b's; -1: wholly below; 0: they overlap."""
    return 1 if a["lo"] > b["hi"] else -1 if a["hi"] < b["lo"] else 0


def relation_text(a: pd.Series, b: pd.Series) -> str:
    """The sentence's verb for a against b, chosen by ``relation``."""
    return {1: "lies wholly above", -1: "lies wholly below", 0: "overlaps"}[relation(a, b)]


def iqm_range(c: pd.DataFrame) -> str:
    lo, hi = sorted((c["iqm"].min(), c["iqm"].max()))
    return f"{num(lo)} to {num(hi)}"


def separating(c: pd.DataFrame) -> list[tuple[pd.Series, pd.Series]]:
    """Every pair of cells of ``c`` with the same value whose CIs separate, higher first."""
    out = []
    for _, g in c.groupby("value", sort=True):
        rs = [r for _, r in g.iterrows()]
        out += [(a, b) for i, a in enumerate(rs) for b in rs[i + 1:] if relation(a, b)]
    return [(a, b) if relation(a, b) > 0 else (b, a) for a, b in out]


def separations_text(c: pd.DataFrame, unit: str) -> str:
    """"no pair of CIs separates", or each pair that does."""
    pairs = separating(c)
    if not pairs:
        return "no pair of the four algos' CIs separates"
    return "CIs separate only for " + "; ".join(
        f"{NAME[a['algo']]} {ci(a)} above {NAME[b['algo']]} {ci(b)} at {unit} {lr(a['value'])}" for a, b in pairs)


# ---- sections ---------------------------------------------------------------------------------


def header(s: Study) -> list[str]:
    sums = [runs.read_summary(q.job.run_dir) for q in s.progs if q.job.status == "finished"]
    versions = sorted({(v.get("versions") or {}).get("jax", "?") for v in sums})
    devices = sorted({str(v.get("device", "?")) for v in sums})
    train = sum(float(v.get("train_time_s", 0)) for v in sums) / 3600
    comp = sum(float(v.get("compile_time_s", 0)) for v in sums) / 60
    return ["# Stability at high learning rates and long inner loops: what the CPU runs show", "",
            "Command: `python experiments/robustness.py` (resumable; `--dry-run` prints the plan), "
            f"{len(sums)} programs on {', '.join(devices)} with jax {', '.join(versions)}, one after another: "
            f"{train:.1f} hours of training and {comp:.0f} minutes of compiling in all (`summary.md`'s last "
            "table). This file is written by `python experiments/robustness.py --summarize` "
            "(experiments/robustness_notes.py) from `scores.csv` (one line per seed) and the programs' "
            "summary.json: every number is looked up, every comparison is computed or checked; the "
            "tables behind them are in `summary.md`.", ""]


def what_ran(s: Study) -> list[str]:
    c, rows = s.cells, s.rows
    lrs = ", ".join(lr(v) for v in s.values("lr"))
    common = set.intersection(*(set(s.values("epochs", e)) for e in rows["env"].unique()))
    eps = ", ".join(lr(v) for v in sorted(common))
    ax = {a: report.seeds_text(c.loc[c["axis"] == a, "rows"]) for a in ("lr", "epochs", "reference")}
    steps = "; ".join(f"{rob.ENVS[e].title} {int(g['steps'].max()):,}" for e, g in rows.groupby("env", sort=False))
    yaml_e = {e: rob.yaml_epochs(rob.ENVS[e]) for e in rows["env"].unique()}
    return ["**What ran.** " + f"{len(yaml_e)} envs, both axes:", "",
            f"- the lr axis: lr in {{{lrs}}} x {', '.join(rob.SGD_ALGOS)}, {ax['lr']} per cell, each env one "
            f"program; trpo (the natural step, max_kl 0.01) as each env's reference line, {ax['reference']};",
            f"- the epochs axis: epochs in {{{eps}}} at lr {lr(rob.FIXED_LR)}, {ax['epochs']} per cell (an env's "
            "YAML epochs point comes from its lr program's first seeds: " + ", ".join(
                f"{rob.ENVS[e].title} {n}" for e, n in yaml_e.items()) + ");",
            f"- env steps per seed, as ran: {steps}. Short of the paper's 1M-5M appendix budgets, so \"final "
            "return\" is also \"how fast\", not only \"how well\";",
            f"- btrpo at beta {lr(beta('btrpo'))}, trpo_kl at beta {lr(beta('trpo_kl'))}, every env's "
            f"clip_eps {clip_eps():g} (the YAMLs).", ""]


def beta(algo: str, env: str = "cartpole") -> float:
    return float(config_lib.load([f"env={rob.ENVS[env].env}", f"algo={algo}"]).hyper.beta)


def clip_eps() -> float:
    vals = {float(config_lib.load([f"env={p.env}"]).hyper.clip_eps) for p in rob.ENVS.values() if p.platform == "cpu"}
    claim(len(vals) == 1, "every env's clip_eps is the same")
    return vals.pop()


def collapse(s: Study) -> list[str]:
    rows = s.rows
    failed = int((rows["status"] == "failed").sum())
    per = "; ".join(f"{rob.ENVS[e].title} {rob.threshold_text(e, s.threshold(e))}" for e in rows["env"].unique())
    return [f"**Collapse**, per env from its own scale: a final return below the env's threshold, a uniformly "
            f"random policy's mean return plus {rob.COLLAPSE_FRACTION:g} of the way to the best final return of "
            f"any seed on the env ({per}); or stopped by the NaN/Inf guard: "
            + ("no row of any program was." if not failed else f"{failed} rows were.")
            + " The random policy's return alone is no threshold where doing nothing beats acting at random "
            f"(MountainCarContinuous: {num(rob.ENVS['mountain_car_continuous'].random_score)}, against 0 for "
            "a car that stays put). `lr_collapse.png` and `epochs_collapse.png` show, per cell, the seeds "
            "ending below the threshold, and of those the *lost* ones: seeds that had scored at or above it at "
            "an earlier evaluation (a collapse from a learned policy, not a failure to learn).", ""]


def totals(c: pd.DataFrame) -> tuple[int, int, int]:
    """(seeds below the threshold, seeds, of those lost) over the cells ``c``."""
    return int(c["collapsed"].sum()), int(c["rows"].sum()), int(c["lost"].sum())


def cartpole(s: Study) -> str:
    e, steps = "cartpole", int(s.rows.loc[s.rows["env"] == "cartpole", "steps"].max())
    slow = s.axis(e, "lr", [1e-4])
    k, n, lost = totals(slow)
    big = s.axis(e, "lr", [v for v in s.values("lr") if v >= 1e-3])
    kb, nb, lb = totals(big)
    mid = {a: s.cell(e, "lr", a, 3e-4) for a in rob.SGD_ALGOS}
    ep = s.axis(e, "epochs")
    at10 = ep[np.isclose(ep["value"], 10)]
    p10, b10, p30 = s.cell(e, "epochs", "ppo", 10), s.cell(e, "epochs", "btrpo", 10), s.cell(e, "epochs", "ppo", 30)
    return (f"- **CartPole-v1**: at lr 1e-4, {k} of {n} seeds end below the threshold within {steps:,} steps "
            f"(IQMs {iqm_range(slow)}), " + claim(lost <= 0.25 * k, f"{lost} of them lost: mostly too slow, "
                                                   "not unstable") + ". "
            f"From lr 1e-3 to 3e-2 every algo's IQM is {iqm_range(big)} and {kb} of {nb} seeds end below the "
            f"threshold ({lb} lost); {separations_text(big, 'lr')}. At lr 3e-4 the algos spread: "
            + ", ".join(named(r) for r in mid.values())
            + f"; BPPO's CI {relation_text(mid['bppo'], mid['trpo_kl'])} TRPO-KL's ({below(mid['bppo'])} BPPO seeds "
            f"below the threshold). Epochs {', '.join(lr(v) for v in s.values('epochs', e))} at lr 1e-3: "
            f"{separations_text(ep, 'epochs')}. "
            + claim(set(at10.nsmallest(2, "iqm")["algo"]) == {"ppo", "btrpo"}
                    and all(r["lost"] * 2 > r["collapsed"] for r in (p10, b10)),
                    f"At 10 epochs PPO {ci(p10)} and BTRPO {ci(b10)} end lowest, most of their seeds lost (PPO "
                    f"{below(p10, True)}; BTRPO {below(b10, True)})")
            + f"; not monotone: at 30 epochs PPO is at {ci(p30)}.")


def acrobot(s: Study) -> str:
    e = "acrobot"
    small = {a: s.cell(e, "lr", a, 3e-4) for a in rob.SGD_ALGOS}
    big = s.axis(e, "lr", [v for v in s.values("lr") if v >= 1e-3])
    worst = {a: int(big.loc[big["algo"] == a, "collapsed"].max()) for a in rob.SGD_ALGOS}
    med = float(big["iqm"].median())
    odd = big[(big["iqm"] - med).abs() > 0.05 * s.scale(e)]
    usual = big.drop(odd.index)
    k, n, lost = totals(pd.DataFrame(small.values()))
    return (f"- **Acrobot-v1**: " + claim(all(small[a]["collapsed"] > worst[a] for a in rob.SGD_ALGOS),
                                          "the instability is at *small* learning rates, for every algo")
            + f": at lr 3e-4, {k} of {n} seeds end below the threshold ("
            + ", ".join(f"{NAME[a]} {int(r['collapsed'])}" for a, r in small.items())
            + f"), {lost} of them lost; every algo's count there is "
            f"above its count at any lr from 1e-3 on (at most {max(worst.values())}). From 1e-3 to 3e-2 the IQMs "
            f"are {iqm_range(usual)}"
            + "".join(f", except {NAME[r['algo']]} at {lr(r['value'])}, {ci(r)} ({below(r)} below)"
                      for _, r in odd.iterrows())
            + f"; {separations_text(big, 'lr')}. Epochs: IQMs {iqm_range(s.axis(e, 'epochs'))}; "
            f"{separations_text(s.axis(e, 'epochs'), 'epochs')}.")


def bimodal(s: Study, env: str) -> tuple[int, int, int]:
    """(seeds within 1 of 0, seeds above 80, seeds) over every healthy row of ``env``."""
    r = s.rows[(s.rows["env"] == env) & (s.rows["status"] == "ok")]["score"]
    return int((r.abs() < 1).sum()), int((r > 80).sum()), len(r)


def mountain_car(s: Study) -> str:
    e = "mountain_car_continuous"
    zero, flag, n = bimodal(s, e)
    at = {v: {a: s.cell(e, "lr", a, v) for a in rob.SGD_ALGOS} for v in (3e-3, 1e-2, 3e-2)}
    hi = at[1e-2]
    ppo_rows = s.rows[(s.rows["env"] == e) & (s.rows["axis"] == "lr") & (s.rows["algo"] == "ppo")
                      & np.isclose(s.rows["lr"], 1e-2)]
    up = ppo_rows.loc[ppo_rows["score"] >= s.threshold(e), "score"]
    e4, e30 = ({a: s.cell(e, "epochs", a, v) for a in rob.SGD_ALGOS} for v in (4, 30))
    return (f"- **MountainCarContinuous-v0**: final returns are bimodal: of the {n} seeds, {zero} end within 1 "
            f"of 0 (the do-nothing optimum: the car stays put) and {flag} above 80 (the flag, ~94). At lr 1e-2, "
            f"{below(hi['ppo'])} PPO seeds end below the threshold"
            + (f" (the {'other' if len(up) == 1 else 'others'} at {', '.join(num(v) for v in up)})" if len(up) else "")
            + f": IQM {ci(hi['ppo'])}; TRPO-KL {ci(hi['trpo_kl'])} ({below(hi['trpo_kl'])}); BPPO "
            f"{ci(hi['bppo'])} ({below(hi['bppo'])}); BTRPO {ci(hi['btrpo'])} ({below(hi['btrpo'])}). BTRPO's CI "
            + (f"{relation_text(hi['btrpo'], hi['ppo'])} PPO's and TRPO-KL's"
               if relation(hi["btrpo"], hi["ppo"]) == relation(hi["btrpo"], hi["trpo_kl"]) else
               f"{relation_text(hi['btrpo'], hi['ppo'])} PPO's and {relation_text(hi['btrpo'], hi['trpo_kl'])} "
               "TRPO-KL's") + (": **at lr 1e-2 BTRPO keeps solving where PPO stops**" if relation(hi["btrpo"], hi["ppo"]) > 0
                           else "") + ". "
            + claim(all(at[3e-3][a]["iqm"] > at[3e-3]["ppo"]["iqm"] and relation(at[3e-3][a], at[3e-3]["ppo"]) == 0
                        for a in OVERLAP),
                    f"At lr 3e-3 the direction is the same (PPO {ci(at[3e-3]['ppo'])}, BTRPO "
                    f"{ci(at[3e-3]['btrpo'])}, BPPO {ci(at[3e-3]['bppo'])}) but the CIs overlap")
            + ". " + claim(at[3e-2]["ppo"]["iqm"] > hi["ppo"]["iqm"],
                           f"Not monotone: at 3e-2 PPO recovers to {ci(at[3e-2]['ppo'])}") + ". "
            + claim(all(e30[a]["collapsed"] > e4[a]["collapsed"] for a in rob.SGD_ALGOS),
                    "The long inner loop hurts every algo: at 30 epochs " + ", ".join(
                        f"{NAME[a]} {ci(r)} ({below(r)} below the threshold, {int(e4[a]['collapsed'])} at 4 epochs)"
                        for a, r in e30.items()))
            + f"; with {report.seeds_text(s.axis(e, 'epochs')['rows'])} a cell "
            f"{separations_text(s.axis(e, 'epochs'), 'epochs')}.")


def pendulum(s: Study) -> str:
    e = "pendulum"
    yaml_lr = float(config_lib.load([f"env={rob.ENVS[e].env}"]).hyper.lr)
    slow = s.axis(e, "lr", [v for v in s.values("lr") if v <= 1e-3])
    k, n, lost = totals(slow)
    at2, at3 = ({a: s.cell(e, "lr", a, v) for a in rob.SGD_ALGOS} for v in (1e-2, 3e-2))
    b, p = at2["bppo"], at2["ppo"]
    gap = min(b["hi"], p["hi"]) - max(b["lo"], p["lo"])
    k3, n3, l3 = totals(pd.DataFrame(at3.values()))
    ep = {v: {a: s.cell(e, "epochs", a, v) for a in rob.SGD_ALGOS} for v in s.values("epochs", e)}
    e4, e30 = ep[min(ep)], ep[max(ep)]
    bt = [ep[v]["btrpo"] for v in sorted(ep)]
    return (f"- **Pendulum-v1**: " + claim(k == n and lost == 0, f"at lr up to 1e-3 every seed ends below the "
                                           f"threshold ({k} of {n}, IQMs {iqm_range(slow)}), none after having "
                                           "been above it: too slow at this budget")
            + f" (the YAML's lr is {lr(yaml_lr)}). Larger steps help up to 1e-2, where "
            + claim(max(at2.values(), key=lambda r: r["iqm"])["algo"] == "bppo",
                    f"BPPO is best at {ci(b)} against PPO {ci(p)}, BTRPO {ci(at2['btrpo'])} and TRPO-KL "
                    f"{ci(at2['trpo_kl'])}")
            + (f"; BPPO's and PPO's CIs overlap by {num(gap)} (from {num(max(b['lo'], p['lo']))} to "
               f"{num(min(b['hi'], p['hi']))}): not a separation" if gap > 0 else
               f"; BPPO's CI lies wholly above PPO's")
            + ". " + claim(all(at3[a]["iqm"] < at2[a]["iqm"] for a in rob.SGD_ALGOS),
                           "At 3e-2 every algo is worse than at 1e-2 (" + ", ".join(named(r) for r in at3.values())
                           + f"), {k3} of {n3} seeds below the threshold, {l3} of them lost")
            + ". On the epochs axis " + claim(
                all(e30[a]["iqm"] > e4[a]["iqm"] for a in rob.SGD_ALGOS) and
                all(relation(e30["btrpo"], e30[a]) < 0 for a in ("ppo", "trpo_kl")),
                "every algo ends higher at 30 epochs than at 4, BTRPO least: " + " → ".join(num(r["iqm"]) for r in bt)
                + f" ({', '.join(lr(v) for v in sorted(ep))} epochs), {ci(bt[-1])} at 30, below PPO's "
                f"{ci(e30['ppo'])} and TRPO-KL's {ci(e30['trpo_kl'])} CIs, {below(bt[-1], True)}; its per-update "
                f"KL there is {num(bt[-1]['kl_exact_med'])} and its max r {num(bt[-1]['ratio_max_med'])} "
                f"(median over seeds) against PPO's {num(e30['ppo']['kl_exact_med'])} and "
                f"{num(e30['ppo']['ratio_max_med'])}") + ".")


def references(s: Study) -> str:
    return "- TRPO (natural step) reference: " + "; ".join(
        f"{rob.ENVS[e].title} {ci(s.ref(e))} ({below(s.ref(e), True)})"
        for e in s.rows["env"].unique()) + "."


def claim_pairs(s: Study) -> list[tuple[pd.Series, pd.Series, str]]:
    """Every (overlap algo, baseline) pair of cells (same env, axis and value) whose CIs separate,
    as (overlap cell, baseline cell, reading): "favours" (the overlap algo above), "against", or
    "equal in practice" where the IQMs differ by less than ``PRACTICAL`` of the env's scale."""
    out = []
    for (env, axis, v), g in s.cells[s.cells["axis"] != "reference"].groupby(["env", "axis", "value"], sort=False):
        by = {r["algo"]: r for _, r in g.iterrows()}
        for a in OVERLAP:
            for b in BASELINES:
                ra, rb = by[a], by[b]
                if relation(ra, rb):
                    small = abs(ra["iqm"] - rb["iqm"]) < PRACTICAL * s.scale(env)
                    out.append((ra, rb, "equal in practice" if small else "favours" if relation(ra, rb) > 0
                                else "against"))
    return out


def pair_text(a: pd.Series, b: pd.Series) -> str:
    unit = "lr" if a["axis"] == "lr" else "epochs"
    where = f"{rob.ENVS[a['env']].title} at {unit} {lr(a['value'])}"
    verb = "above" if relation(a, b) > 0 else "below"
    return f"{where}: {NAME[a['algo']]} {ci(a)} {verb} {NAME[b['algo']]} {ci(b)}"


def separations(s: Study) -> list[str]:
    pairs = claim_pairs(s)
    groups = {r: [pair_text(a, b) for a, b, rr in pairs if rr == r] for r in ("favours", "against", "equal in practice")}
    total = len(s.cells[(s.cells["axis"] != "reference") & (s.cells["algo"] == OVERLAP[0])]) * len(OVERLAP) * len(BASELINES)
    return [f"**Separations.** Of the {total} comparisons of an overlap algo with a KL/ratio baseline (bppo or "
            "btrpo against ppo or trpo_kl, same env, axis and value), the CIs separate in "
            f"{len(pairs)}:", "",
            f"- in the claim's favour ({len(groups['favours'])}): " + ("; ".join(groups["favours"]) or "none") + ";",
            f"- against it ({len(groups['against'])}): " + ("; ".join(groups["against"]) or "none") + ";",
            f"- equal in practice ({len(groups['equal in practice'])}; IQMs within {PRACTICAL:.0%} of the env's "
            "scale, best minus random): " + ("; ".join(groups["equal in practice"]) or "none") + ".", "",
            "Everywhere else the CIs overlap.", ""]


def kl_cells(s: Study, a: str, b: str, axis: str = "lr") -> tuple[int, int, list[str]]:
    """(cells where a's per-update KL exceeds b's, cells, the exceptions as text)."""
    more, n, bad = 0, 0, []
    for (env, v), g in s.cells[s.cells["axis"] == axis].groupby(["env", "value"], sort=False):
        g = g.set_index("algo")
        n += 1
        if g.loc[a, "kl_exact_med"] > g.loc[b, "kl_exact_med"]:
            more += 1
        else:
            bad.append(f"{rob.ENVS[env].title} at {axis} {lr(v)}, KL {num(g.loc[a, 'kl_exact_med'])} against "
                       f"{num(g.loc[b, 'kl_exact_med'])}")
    return more, n, bad


def mechanism(s: Study) -> list[str]:
    more, n, bad = kl_cells(s, "bppo", "ppo")
    emore, en, _ = kl_cells(s, "bppo", "ppo", "epochs")
    c1, c3 = ({a: s.cell("cartpole", "lr", a, v) for a in rob.SGD_ALGOS} for v in (1e-3, 3e-2))
    m2 = {a: s.cell("mountain_car_continuous", "lr", a, 1e-2) for a in rob.SGD_ALGOS}
    eps = clip_eps()
    top = [(env, v) for (env, ax, v), g in s.cells[s.cells["axis"] != "reference"].groupby(["env", "axis", "value"])
           if g.set_index("algo")["kl_exact_med"].idxmax() == "btrpo"]
    cells_n = s.cells[s.cells["axis"] != "reference"].groupby(["env", "axis", "value"]).ngroups
    cp = s.axis("cartpole", "lr", [v for v in s.values("lr") if v >= 1e-3])
    ratio = float((s.cells["h2_exact_med"] / s.cells["kl_exact_med"]).median())
    kl = lambda r: num(r["kl_exact_med"])  # noqa: E731
    return ["**The mechanism** (`lr_ratios.png`, `epochs_ratios.png`: per-update statistics, each seed's mean "
            "over its updates, median over seeds) **does not look the way the paper argues at equal settings.**", "",
            f"- BPPO's updates move the policy more than PPO's (a larger per-update KL) in {more} of {n} lr-axis "
            f"cells and {emore} of {en} epochs-axis cells; not in " + "; ".join(bad) + ". CartPole at lr 1e-3: "
            f"KL {kl(c1['bppo'])} against {kl(c1['ppo'])}, p99 of r {num(c1['bppo']['ratio_p99_med'])} against "
            f"{num(c1['ppo']['ratio_p99_med'])}; at lr 3e-2: KL {kl(c3['bppo'])} against {kl(c3['ppo'])}, the "
            f"largest r of a run {num(c3['bppo']['ratio_max_peak_med'])} against "
            f"{num(c3['ppo']['ratio_max_peak_med'])}; MountainCarContinuous at 1e-2: KL {kl(m2['bppo'])} against "
            f"{kl(m2['ppo'])}, p99 of r {num(m2['bppo']['ratio_p99_med'])} against {num(m2['ppo']['ratio_p99_med'])}.",
            f"- The cause is the clip itself, not a fault. BPPO clips q = sqrt(r) to [1 - {eps:g}, 1 + {eps:g}] "
            "(overlap_jax/core/surrogates.py, `sqrt_clip_term`), so r is clipped only outside "
            f"[{num((1 - eps) ** 2)}, {num((1 + eps) ** 2)}]: a wider band than PPO's [{num(1 - eps)}, "
            f"{num(1 + eps)}] at the same epsilon. At the YAMLs' clip_eps {eps:g}, \"BPPO bounds r\" means a "
            "looser bound, not a tighter one.",
            f"- BTRPO at beta {lr(beta('btrpo'))}: its per-update KL is the largest of the four in {len(top)} of "
            f"{cells_n} cells; on CartPole from lr 1e-3 on it is "
            f"{iqm_range_of(cp[cp['algo'] == 'btrpo'], 'kl_exact_med')} where TRPO-KL at beta "
            f"{lr(beta('trpo_kl'))} allows {iqm_range_of(cp[cp['algo'] == 'trpo_kl'], 'kl_exact_med')}. Per unit of "
            "change, the (1 - q)^2 penalty (in expectation 2 H^2) is weaker than the KL penalty at the same beta: "
            f"H^2 is about KL / 4 for small steps (median H^2 / KL over these cells: {num(ratio)}), so 2 H^2 is "
            "about KL / 2. Equal betas are not equal trust regions.",
            "- " + claim(relation(m2["btrpo"], m2["ppo"]) > 0 and m2["btrpo"]["kl_exact_med"] > m2["ppo"]["kl_exact_med"],
                         f"Where BTRPO holds up (MountainCarContinuous at lr 1e-2) it moves *more* per update than "
                         f"PPO (KL {kl(m2['btrpo'])} against {kl(m2['ppo'])}), not less")
            + ": what keeps its seeds off the do-nothing optimum there is not a smaller step. These runs do not "
            "say what it is (exploration from the larger moves is one candidate; nothing here tests it).", ""]


def iqm_range_of(c: pd.DataFrame, col: str) -> str:
    return f"{num(c[col].min())}-{num(c[col].max())}"


def further(s: Study) -> list[str]:
    eps = clip_eps()
    eseeds = report.seeds_text(s.cells.loc[s.cells["axis"] == "epochs", "rows"])
    gpu = [k for k, p in rob.ENVS.items() if p.platform != "cpu" and k not in set(s.rows["env"])]
    return ["**What would test the claim further.** Matched trust-region sizes rather than matched "
            "hyperparameter values (BPPO's epsilon chosen so that its r band equals PPO's, eps_q = "
            f"sqrt(1 + {eps:g}) - 1 = {num(math.sqrt(1 + eps) - 1)}; BTRPO's beta so that its per-update KL "
            f"equals TRPO-KL's); more seeds on the epochs axis ({eseeds} a cell cannot separate a bimodal "
            "MountainCarContinuous); and a task where PPO itself fails at high lr without a do-nothing optimum."
            + (f" No {', '.join(gpu)} rows are in scores.csv: the GPU call (`python experiments/robustness.py "
               f"--envs {','.join(gpu)} --axes lr --train-only`) has not run into this directory." if gpu else ""), ""]


def markdown(cells: pd.DataFrame, rows: pd.DataFrame, progs: Sequence[rob.Program]) -> str:
    """notes.md's text from the study's cells, rows and programs (``NotesError`` where a sentence
    the file says is not borne out)."""
    s = Study(cells, rows, progs)
    lines = header(s) + what_ran(s) + collapse(s)
    lines += ["**The paper's claim** is that overlap trust regions keep updates stable at large steps (BPPO "
              "bounds r, BTRPO smooths ratio excursions), and its limitations warn that large learning rates or "
              "long inner loops may break the first-order argument. What these runs show, env by env:", "",
              cartpole(s), acrobot(s), mountain_car(s), pendulum(s), references(s), ""]
    lines += separations(s) + mechanism(s) + further(s)
    return "\n".join(wrap(line) for line in lines)


def wrap(line: str, width: int = 104) -> str:
    """A paragraph or list item in lines of at most ``width`` (list items indented under their text)."""
    if line.startswith("#") or len(line) <= width:
        return line
    return textwrap.fill(line, width, subsequent_indent="  " if line.startswith("- ") else "",
                         break_long_words=False, break_on_hyphens=False)


def covers(rows: pd.DataFrame) -> bool:
    """notes.md reads the four CPU envs on both axes, with trpo."""
    have = {(e, a) for e, a in zip(rows["env"], rows["axis"])}
    return all((e, a) in have for e in rob.CPU_ENVS for a in ("lr", "epochs", "reference"))


def write(path: str, cells: pd.DataFrame, rows: pd.DataFrame, progs: Sequence[rob.Program]) -> None:
    runs.write_text(path, markdown(cells, rows, progs))
