"""Report section ``tragedy`` (numbered in analysis/outline.py): the reward games, their equilibria and price of anarchy, and where the learners ended."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import curves
from analysis import figures
from analysis import games
from analysis.outline import number, title
from analysis.robustness import FALL
from analysis.seed_figures import road_arrays
from analysis.text import Context, Report
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.scenario import Scenario


def _write_tragedy(report: Report, data: dict, specs: dict[str, Scenario], quick: bool) -> None:
    """The reward games: occupancy, equilibria of every game, price of anarchy, where learners ended."""
    ep50, _ = data["abstract_50"]
    s50 = specs["abstract_50"]
    drivers = int(s50.drivers.count[0])
    capacity, weight = road_arrays(s50, drivers)
    optimum = optimal_allocation(drivers, capacity, weight)
    report.figure(figures.occupancy_heatmaps(ep50, capacity, ("local", "quicr"), weight=weight,
                                             optimum=optimum.occupancy),
                  "tragedy_heatmap.png",
                  f"Occupancy over capacity k_j/c_j per road during learning, {drivers} drivers, mean over "
                  f"{s50.learning.seeds} seeds in bins of {s50.learning.episodes // 40} episodes; road labels give "
                  "(w_j, c_j); the right-hand strip (★) is the exact optimum k*_j/c_j")
    last = ep50[(ep50.get("phase", "train") == "train") & (ep50["episode"] >= int(0.9 * s50.learning.episodes))]
    columns = [f"k_{j}" for j in range(len(capacity))]
    table = pd.DataFrame({"road": range(len(capacity)), "weight w_j": weight, "capacity c_j": capacity,
                          "optimum k_j": optimum.occupancy.astype(float)})
    for algorithm in ("local", "quicr"):
        table[f"{algorithm} k_j (final)"] = last[last["algorithm"] == algorithm][columns].mean().to_numpy()
        table[f"{algorithm} k_j / c_j"] = table[f"{algorithm} k_j (final)"] / capacity
    report.add("Multi-step, end of learning (last 10 % of episodes, mean over seeds) against the exact optimum:", "")
    report.table(table, ".2f")

    starts = 20 if quick else 200
    s1 = specs["abstract_single"]
    n1 = int(s1.drivers.count[0])
    cap1, w1 = road_arrays(s1, n1)
    eq = games.equilibria_table(n1, cap1, w1, starts)
    report.add(
        f"**The games.** Each learner is paid its own reward, so it plays its own game: Q the *global* game, local Q "
        "the *local* game (the whole road's utility f_j(k_j)), QUICR the *quicr* game (its marginal contribution), DL "
        "the *dl* game and the selfish learner the *per_driver* game (w_j e^(−k_j/c_j)). Each is a congestion game "
        "with a potential, so best-response dynamics end at a pure Nash equilibrium. Below: the equilibria reached "
        f"from {starts} uniform random starts per game ({n1} drivers; uniqueness means all {starts} runs ended in the "
        "same allocation, which is evidence, not proof), and the price of anarchy G*/G(worst equilibrium found). "
        "global, quicr and dl share one payoff table (a move changes every one of them by ΔG), hence the same "
        "equilibria; for dl this holds for *any* fixed counterfactual road, the start road included, because the "
        "counterfactual term does not depend on the driver's choice.", "")
    learned_rows = []
    selfish_ep, _ = data["abstract_single_selfish"]
    reached: dict[str, dict[str, float]] = {}
    for algorithm in ("q", "local", "quicr", "dl", "per_driver"):
        one = games.learned_outcome(selfish_ep if algorithm == "per_driver" else data["abstract_single"][0],
                                    algorithm, cap1, w1)
        reached.setdefault(algorithm, {})["single-step"] = one["performance"]
        multi = games.learned_outcome(ep50, algorithm, capacity, weight) if algorithm in set(ep50["algorithm"]) else None
        if multi is not None:
            reached[algorithm]["multi-step"] = multi["performance"]
        game = games.GAME_OF[algorithm]
        row = eq.set_index("game").loc[game]
        learned_rows.append({
            "learner": algorithm, "its game": game, "worst equilibrium G/G*": row["worst G/G*"],
            "price of anarchy": row["price of anarchy"],
            "single-step: learned G/G*": one["performance"],
            "single-step: moves to an equilibrium (median)": one["moves"],
            "multi-step: learned G/G*": multi["performance"] if multi else math.nan,
            "multi-step: moves to an equilibrium (median)": multi["moves"] if multi else math.nan,
            "multi-step: G/G* of that equilibrium": multi["equilibrium reached"] if multi else math.nan,
        })
    report.table(eq.drop(columns=["_values"]))
    report.figure(games.figure(eq, reached), "nash_equilibria.png",
                  f"G/G* of every equilibrium found per reward game (bars; best-response dynamics from {starts} random "
                  f"starts, {n1} drivers) and where each learner ended (circle: single-step, square: multi-step "
                  "T = 8; mean over seeds of the last 10 % of episodes)")
    report.add("Each learner beside its game's equilibrium. From every final episode's allocation (last 10 %), "
               "best-response dynamics of the learner's *own* game run to an equilibrium; \"moves\" is the median "
               "number of single-driver moves that takes (0: the learner sat at an equilibrium of its game):", "")
    report.table(pd.DataFrame(learned_rows))
    local_single = games.learned_outcome(data["abstract_single"][0], "local", cap1, w1)
    local_multi = games.learned_outcome(ep50, "local", capacity, weight)
    report.add(_reading(eq, local_single, local_multi, reached, n1), "")
    report.add(distance_reading(pd.DataFrame(learned_rows)), "")
    report.add(overuse_reading(table["local k_j (final)"].to_numpy() - optimum.occupancy, weight, capacity), "")
    unweighted = unweighted_tragedy(report.out / "data" / ("robustness-quick" if quick else "robustness") / "summary.csv")
    if unweighted:
        report.add(unweighted, "")


def spearman(a: np.ndarray, b: np.ndarray, draws: int = 20_000) -> tuple[float, float]:
    """Spearman's ρ between ``a`` and ``b`` (average ranks for ties) and its two-sided permutation p over
    ``draws`` shuffles of ``a``'s ranks (a fixed generator: reproducible)."""
    x, y = (pd.Series(v).rank().to_numpy() for v in (a, b))
    x, y = x - x.mean(), y - y.mean()
    scale = np.sqrt((x ** 2).sum() * (y ** 2).sum())
    rho = float(x @ y / scale)
    shuffled = np.random.default_rng(0).permuted(np.tile(x, (draws, 1)), axis=1)  # one permutation per row
    hits = int((np.abs(shuffled @ y) / scale >= abs(rho) - 1e-12).sum())
    return rho, (hits + 1) / (draws + 1)


def overuse_reading(overuse: np.ndarray, weight: np.ndarray, capacity: np.ndarray) -> str:
    """Which road property multi-step local Q's overuse k_j − k*_j follows: the weight w_j, w_j·c_j, or neither.

    w_j·c_j/e is a road's largest utility (f_j(k) = w_j k e^(−k/c_j) peaks at k = c_j), what the local game
    pays for; the seed's account of the Tragedy names the weight (Sec. 5.2). Each ρ gets a permutation p over
    the roads, and roads with the same (w_j, c_j) show what the position on the line adds.
    """
    (by_weight, p_weight), (by_size, p_size) = spearman(overuse, weight), spearman(overuse, weight * capacity)
    text = (f"**Which roads are overused.** Multi-step local Q's overuse k_j − k*_j (table above) has Spearman "
            f"ρ = {by_weight:+.2f} (permutation p = {p_weight:.2g}) with the weight w_j and ρ = {by_size:+.2f} "
            f"(p = {p_size:.2g}) with w_j·c_j, the road's largest utility (f_j peaks at k = c_j at w_j c_j/e), over "
            f"{overuse.size} roads; ρ is computed on the unrounded mean occupancies (the table prints them rounded, "
            "and ranks of rounded values can tie where the unrounded ones do not). ")
    twins = [(i, j) for i in range(overuse.size) for j in range(i + 1, overuse.size)
             if weight[i] == weight[j] and capacity[i] == capacity[j]]
    gaps = [(i, j, overuse[i] - overuse[j]) for i, j in twins]
    if gaps:
        i, j, gap = max(gaps, key=lambda g: abs(g[2]))
        text += (f"Roads {i} and {j} have the same (w, c) = ({weight[i]:g}, {capacity[i]:.1f}) and overuse "
                 f"{overuse[i]:+.2f} against {overuse[j]:+.2f}. ")
    significant = [name for name, p in (("the weight", p_weight), ("w_j·c_j", p_size)) if p < curves.ALPHA]
    if not significant:
        text += ("Neither correlation is significant at 0.05, so these 9 roads do not show which property the overuse "
                 "follows" + ("; the twin roads show that it depends on more than (w, c), for instance the road's "
                              "place on the line (drivers start uniformly and move one road per step)" if gaps and
                              abs(gap) > 1.0 else "") + ".")
    elif len(significant) == 2:
        text += ("Both correlations are significant; the overuse follows "
                 + ("w_j·c_j more closely" if abs(by_size) > abs(by_weight) else "the weight at least as closely") + ".")
    else:
        text += f"Only the correlation with {significant[0]} is significant at 0.05."
    return text


def distance_reading(learned: pd.DataFrame) -> str:
    """How far each learner ends from an equilibrium of its own game, single-step against multi-step."""
    single = learned["single-step: moves to an equilibrium (median)"].dropna()
    multi = learned["multi-step: moves to an equilibrium (median)"].dropna()
    text = (f"**How near the equilibria.** The learners end a median of {single.min():.0f}–{single.max():.0f} "
            f"single-driver moves from an equilibrium of their own game in the single-step problem, "
            f"{multi.min():.0f}–{multi.max():.0f} in the multi-step one (50 drivers). ")
    if multi.min() > single.max():
        text += ("In the multi-step problem every learner is further from its game's equilibrium than any is in the "
                 "single-step one: there an equilibrium bounds where a learner could settle, and does not describe "
                 "where it ends.")
    elif multi.min() > 0:
        text += "No multi-step learner sits at an equilibrium of its game."
    return text


def unweighted_tragedy(summary_csv: Path) -> str:
    """What the robustness grid says of the Tragedy without weights, from its cell table (nothing if absent).

    The unweighted road set drops the weights but keeps the unequal capacities, so some roads remain more beneficial
    than others: a rise and fall there shows only that it does not need unequal weights. The grid decides
    it by rule 4 (``local_rule4``: 1 holds, 0.5 in part, 0 not, empty no verdict) in the cells with rule 4's seeds, and describes
    it by a looser test (``local_falls``) in every cell; a table without rule 4's column gives the looser test alone.
    """
    if not summary_csv.exists():
        return ""
    cells = pd.read_csv(summary_csv)
    if "roads" not in cells or "local_falls" not in cells or "unweighted" not in set(cells["roads"]):
        return ""

    def counts(roads: str, column: str, decided: bool = False, at: list[int] | None = None) -> str:
        sel = cells[cells["roads"] == roads]
        if decided:
            sel = sel[sel[column].notna()]
        if at is not None:
            sel = sel[sel["drivers"].isin(at)]
        return "; ".join(f"{int((g[column] == 1).sum())} of {len(g)} cells at {n} drivers" for n, g in sel.groupby("drivers"))

    weighted = (cells["roads"] == "default").any()
    loose = (f"the seed-averaged curve's peak (in blocks of 1 % of the episodes) clears the random level by {FALL:g} "
             f"and the final value is {FALL:g} below the peak, on all the cell's seeds at once, with no held-out "
             "seeds and no CI")
    rule4 = "local_rule4" in cells and cells["local_rule4"].notna().any()
    if rule4:
        judged = cells[cells["local_rule4"].notna()]
        sizes = sorted(int(n) for n in judged["drivers"].unique())
        rest = sorted(int(n) for n in set(cells["drivers"]) - set(sizes))
        held = int(((cells["roads"] == "unweighted") & (cells["local_rule4"] == 1)).sum())
        text = (f"**Without weights.** The robustness grid (section {number('robustness')}) applies rule 4 to local Q "
                f"in every cell with its seeds ({', '.join(map(str, sizes))} drivers): on the unweighted road set, "
                f"where every road has weight 1, local Q rises and then falls by rule 4 in "
                f"{counts('unweighted', 'local_rule4', True)}"
                + (f" (on the default, weighted roads: {counts('default', 'local_rule4', True)})" if weighted else "")
                + ". "
                + (f"At {', '.join(map(str, rest))} drivers rule 4 decides no cell (too few seeds for its held-out "
                   f"test); a looser test there ({loose}) finds it in {counts('unweighted', 'local_falls', at=rest)}"
                   + (f" (weighted: {counts('default', 'local_falls', at=rest)})" if weighted else "") + ". "
                   if rest else ""))
        if held:
            from analysis.robustness import road_sets

            capacity = road_sets()["unweighted"][0]
            low, high = min(capacity) * sizes[0] / 500, max(capacity) * sizes[0] / 500
            decided = int((judged["roads"] == "unweighted").sum())
            text += (f"By rule 4, then, local Q can rise and fall with every weight 1: in {held} of the {decided} "
                     "unweighted cells rule 4 decides, not in every one. The unweighted set keeps the default "
                     f"set's unequal capacities ({low:.1f} to {high:.1f} at {sizes[0]} drivers), so a road's reward "
                     "k·exp(−k/c_j) still differs from road to road (its largest value, c_j/e at k = c_j, grows with "
                     "the capacity): some roads remain more beneficial than others, and the seed's account of the "
                     "Tragedy (drivers overusing the more beneficial roads, Sec. 5.2) is not removed by dropping the "
                     "weights. What is measured is only that the rise and fall does not need unequal weights; whether "
                     "it needs unequal roads at all (equal capacities and weights) was not run. The counts are over "
                     "the cells rule 4 decides (one test per cell), without a correction for the number of tests.")
        else:
            text += ("By rule 4, without weights local Q does not rise and fall in any cell, as the seed's account "
                     "(overused high-weight roads) expects.")
        return text
    parts = [counts("unweighted", "local_falls")]
    base = f" (on the default, weighted roads: {counts('default', 'local_falls')})" if weighted else ""
    # The reading rests on the cells with rule 1's seeds only (the smallest driver count's; the 500-driver cells
    # have fewer seeds and are descriptive).
    smallest = int(cells["drivers"].min())
    held = int(cells[(cells["roads"] == "unweighted") & (cells["drivers"] == smallest)]["local_falls"].sum())
    text = (f"**Without weights.** The robustness grid (section {number('robustness')}) finds local Q's rise and fall on the unweighted "
            f"road set, where every road has weight 1, in {'; '.join(parts)}{base}. Its test is looser than rule 4: "
            f"{loose}. ")
    if held:
        # The looser test is all there is on these cells, so what it suggests is marked as a conjecture.
        text += (f"By that test, at {smallest} drivers, local Q rises and falls where no road is more beneficial than "
                 "another. Conjecture (this report's, not tested here): a rise and fall of that kind does not need "
                 "drivers overusing high-weight roads, the seed's account of the Tragedy (Sec. 5.2); rule 4's held-out "
                 "test was not run on these cells.")
    else:
        text += "Without weights the Tragedy does not appear, as the seed's account (overused high-weight roads) expects."
    return text


def _reading(eq: pd.DataFrame, local_single: dict, local_multi: dict, reached: dict, drivers: int) -> str:
    """The section's reading, each interpretive clause printed only where the numbers above bear it out."""
    games_at = eq.set_index("game")
    local_eq, selfish_eq = games_at.loc["local", "worst G/G*"], games_at.loc["per_driver", "worst G/G*"]
    top = int(np.argmax(local_single["occupancy"]))
    heavy = np.argsort(local_multi["occupancy"])[::-1][:2]
    single = local_single["performance"]
    text = (f"**Reading.** Single-step local Q puts {local_single['occupancy'][top]:.1f} of {drivers} drivers on road "
            f"{top} and ends at G/G* {single:.3f}; the local game's equilibrium is at {local_eq:.3f} (price of anarchy "
            f"{games_at.loc['local', 'price of anarchy']:.1f}), the per-driver game's at {selfish_eq:.3f}. ")
    if abs(single - local_eq) < abs(single - selfish_eq):
        text += ("Local Q ends nearer the local game's equilibrium than the per-driver one's: the Tragedy of the Commons "
                 "it shows is the local game's. ")
    else:
        text += "Local Q ends nearer the per-driver game's equilibrium than the local game's. "
    text += (f"In the multi-step problem (T = 8) local Q ends at {local_multi['performance']:.3f} with "
             f"{local_multi['occupancy'][heavy[0]]:.1f} drivers on road {heavy[0]} and "
             f"{local_multi['occupancy'][heavy[1]]:.1f} on road {heavy[1]}, a median of {local_multi['moves']:.0f} "
             f"selfish moves from its game's equilibrium (which would end at {local_multi['equilibrium reached']:.3f} "
             "of G*). ")
    aligned = {a: reached[a]["multi-step"] for a in ("q", "quicr", "dl") if "multi-step" in reached.get(a, {})}
    if aligned:
        closest = max(aligned, key=aligned.get)
        text += ("Of the aligned learners (whose games' equilibria are local optima of G), "
                 + ", ".join(f"{a} {v:.3f}" for a, v in aligned.items())
                 + f" in the multi-step problem: {closest} ends closest to G*. ")
    text += ("DL's multi-step reward also depends on the road at step T − 1, which a game on final allocations cannot "
             f"express; its through-time alignment is measured in section {number('alignment')}.")
    return text


def section(ctx: Context) -> str:
    """The Tragedy section: the reward games, their equilibria and where the learners ended."""
    report = ctx.report()
    report.add(title("tragedy", "The Tragedy of the Commons: the reward games"), "")
    _write_tragedy(report, ctx.data, ctx.specs, ctx.args.quick)
    return report.text()
