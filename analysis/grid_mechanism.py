"""Section 2.7: the seed's Sec. 4.2 mechanism sentences, measured in the grid world (alignment and sensitivity).

The seed explains Fig. 3 by its rewards' properties (Sec. 3.3's alignment and sensitivity): Q's agents have little
influence on their reward, QUICR's reward is aligned and highly sensitive, DL's dl_t is "even more sensitive" than
d but not aligned. :mod:`quicr_traffic.grid_alignment` measures both properties on episode returns; this module
runs it on Fig. 3's problem (Edge, 40 agents, state (step, square)) on the states of uniformly random agents (the
start of learning, the same for every learner) and of each learner's policy at Fig. 3's budget, and judges each
sentence by the rules of :data:`MECHANISM_RULE`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis import curves
from analysis.canvas import pyplot
from analysis.gridworld import (
    COUNTERFACTUAL,
    EPISODE_COUNTERFACTUAL,
    FIGURE_BUDGET,
    MECHANISM_RUNS,
    STATE,
    _above_level,
    above,
    above_text,
    below,
    better_outcome,
    ci_text,
    decide,
    paired,
    verdict,
)
from analysis.outline import number as section_number
from analysis.outline import subtitle
from quicr_traffic.gridworld import GridProblem
from quicr_traffic.learners import LearningConfig
from quicr_traffic.scenario import Scenario

#: The policies whose states are sampled, beside uniformly random agents' (``random``).
POLICIES = ("q", "quicr", "quicr_episode", "dl")
#: What a row calls each source of states.
STATES_OF = {"random": "states of uniformly random agents (the start of learning)", "q": "Q's learned states",
             "quicr": "QUICR's learned states (this package's variant)",
             "quicr_episode": "QUICR's learned states (the seed's definition)", "dl": "DL's learned states"}
#: Each reading of QUICR: its scheme, the counterfactual its rows name, and the policy whose states are its own.
READINGS = (("quicr", COUNTERFACTUAL), ("quicr_episode", EPISODE_COUNTERFACTUAL))
#: Sensitivity's line: an agent's own deviation moves its return as much as every other agent's together (Sec. 3.3's
#: "more sensitive to its own actions than to other agents' actions").
SENSITIVE = 1.0

MECHANISM_RULE = (
    "**Rules of this part** (`analysis/grid_mechanism.py`). Each property is a mean over seeds with its 95 % "
    "bootstrap CI and the sign-flip p of its difference from its line (the seed is the unit). *Aligned*: the "
    f"alignment's CI lies at or above {curves.ALIGNED:g} (at least {curves.ALIGNED:g} of the deviations move the "
    "agent's return with the sign of ΔG, section 1's line); *not aligned*: its CI lies below it. *Sensitive* (an "
    f"agent's own action moves its return more than every other agent's action together, Sec. 3.3): the "
    f"sensitivity's CI lies above {SENSITIVE:g}; *little influence*: it lies below {SENSITIVE:g}. \"DL's reward is "
    "more sensitive than QUICR's\": the paired (by seed, on the same states and deviations) difference of the two "
    "sensitivities is above 0 by the Scope's rule 2. A test whose CI straddles its line is undecided, and a row "
    "whose words an undecided test leaves open has no verdict, as in the rest of this section. \"Aligned and "
    "highly sensitive\" is consistent when both hold, partly consistent when one does, not consistent when neither "
    "does. Each sentence is read on the states of uniformly random agents (the start of learning, what \"at "
    "first\" reads) and on the learned states of the policy it names (the DL-against-QUICR sentence on DL's and on "
    "QUICR's, three in all), each a case of it; the sentence's verdict is their common word, or mixed. Two readings "
    "follow from the definitions, not from the data, and are printed as such: QUICR's alignment with the seed's "
    "definition is 1 by construction (its return is G − G₋ᵢ, and G₋ᵢ does not hold agent i), and a reward that "
    "every agent's action moves alike, as the global reward, has a sensitivity near 1/(n − 1) with the n − 1 other "
    "agents deviating at once, so the sentence on Q reads how far below 1 it lies, not whether."
)


@dataclass(frozen=True)
class Mechanism:
    """Per-seed alignment and sensitivity of every scheme on every source of states.

    Attributes:
        values: ``(states, scheme, column)`` -> per-seed values, shape ``(seeds,)``; ``states`` is ``random`` or a
            policy of :data:`POLICIES`, ``column`` ``alignment``, ``alignment_last_step`` or ``sensitivity``.
        performance: policy -> per-seed mean G / bound of its sampled episodes, shape ``(seeds,)``.
        seeds, episodes, samples: trials, training episodes per trial, sampled episodes per (trial, states).
    """

    values: dict[tuple[str, str, str], np.ndarray]
    performance: dict[str, np.ndarray]
    seeds: int
    episodes: int
    samples: int

    def of(self, states: str, scheme: str, column: str = "sensitivity") -> np.ndarray:
        return self.values[(states, scheme, column)]


def measure_mechanism(problem: GridProblem, config: LearningConfig, seed: int, seeds: int, episodes: int,
                      samples: int) -> Mechanism:
    """Train each policy of :data:`POLICIES` on ``problem`` (``seeds`` trials of ``episodes``), sample ``samples``
    episodes of each trial's final policy and of uniformly random agents, and measure every scheme on them
    (:func:`quicr_traffic.grid_alignment.learned_alignment`; the random agents' episodes and deviations are drawn
    from ``seed`` and the trial alone)."""
    from quicr_traffic import grid_alignment

    trials = list(range(seeds))
    learned = grid_alignment.learned_alignment(problem, POLICIES, episodes=episodes, samples_per_trial=samples,
                                               trials=trials, seed=seed, config=config)
    frames = [learned]
    for trial in trials:
        rng = np.random.default_rng([seed, trial, grid_alignment.DEVIATION_STREAM, 1])
        sample = grid_alignment.random_policy_episodes(problem, samples, rng)
        frame = grid_alignment.measure(problem, sample, rng)
        frame.insert(0, "performance", float(sample.performance.mean()))
        frame.insert(0, "trial", trial)
        frame.insert(0, "algorithm", "random")
        frames.append(frame)
    table = pd.concat(frames, ignore_index=True).sort_values(["algorithm", "scheme", "trial"])
    values = {(states, scheme, column): group[column].to_numpy(dtype=float)
              for (states, scheme), group in table.groupby(["algorithm", "scheme"])
              for column in ("alignment", "alignment_last_step", "sensitivity")}
    performance = {states: group.groupby("trial")["performance"].first().to_numpy(dtype=float)
                   for states, group in table.groupby("algorithm")}
    return Mechanism(values, performance, seeds, episodes, samples)


def _line_outcome(values: np.ndarray, line: float) -> tuple[bool | None, tuple]:
    """Whether per-seed ``values`` lie above ``line`` by their CI: True, False (below), None (straddling)."""
    diff = _above_level(values, line)
    return better_outcome(diff), diff


def _property_text(name: str, values: np.ndarray, line: float, claimed: str) -> str:
    """A property's mean [CI] and where it stands against ``line``, the side the sentence ``claimed`` ("above" or
    "below") named: a test against the sentence says "by rule 2: contradicted" (a not consistent word rests on its p)
    and "not shown" (an asserting word does not), as every section's rows say it (the verdict table reads them)."""
    diff = _above_level(values, line)
    mean, lo, hi = line + diff[0], line + diff[1], line + diff[2]
    side = "above" if above(diff) else "below" if below(diff) else None
    stats = f"p = {diff[3]:.2g}, n = {diff[4]}"
    other = "below" if claimed == "above" else "above"
    where = (f"{side} {line:g}, {stats}" if side == claimed else
             f"{side} {line:g}, {stats}: by rule 2: contradicted, not shown {claimed} it" if side else
             f"not told apart from {line:g}, {stats}: not shown {claimed} or {other} it")
    return f"{name} {mean:.3f} [{lo:.3f}, {hi:.3f}] ({where})"


def little_influence_row(m: Mechanism, states: str) -> tuple[str, str, str]:
    """"Q's agents have little influence on their reward": the global reward's sensitivity below 1."""
    outcome, _ = _line_outcome(m.of(states, "global"), SENSITIVE)
    word, why = decide(lambda o: verdict(o["sensitivity below 1"]),
                       {"sensitivity below 1": None if outcome is None else not outcome})
    text = _property_text("global reward's sensitivity", m.of(states, "global"), SENSITIVE, "below")
    claim = f"Q: each agent has little influence on its reward (Sec. 4.2) — {STATES_OF[states]}; {STATE}"
    return claim, text + (f"; {why}" if why else ""), word


def aligned_and_sensitive_row(m: Mechanism, states: str, scheme: str, counterfactual: str) -> tuple[str, str, str]:
    """"QUICR's reward is both aligned to the system goal and highly sensitive to the agent's actions"."""
    aligned, _ = _line_outcome(m.of(states, scheme, "alignment"), curves.ALIGNED)
    sensitive, _ = _line_outcome(m.of(states, scheme), SENSITIVE)
    word, why = decide(lambda o: verdict(o["aligned"] and o["sensitive"], partly=o["aligned"] or o["sensitive"]),
                       {"aligned": aligned, "sensitive": sensitive})
    identity = " (1 by construction: the return is G − G₋ᵢ)" if scheme == "quicr_episode" else ""
    text = "; ".join((_property_text("alignment", m.of(states, scheme, "alignment"), curves.ALIGNED, "above")
                      + identity, _property_text("sensitivity", m.of(states, scheme), SENSITIVE, "above")))
    claim = (f"QUICR's reward is aligned with the system goal and highly sensitive (Sec. 4.2) — {STATES_OF[states]}; "
             f"{STATE}; {counterfactual}")
    return claim, text + (f"; {why}" if why else ""), word


def dl_more_sensitive_row(m: Mechanism, states: str, scheme: str, counterfactual: str) -> tuple[str, str, str]:
    """"dl_t ... even more sensitive to the agent's actions than the d reward": DL − QUICR sensitivity above 0."""
    diff = paired(m.of(states, "dl"), m.of(states, scheme))
    outcome = better_outcome(diff)
    word, why = decide(lambda o: verdict(o["DL − QUICR"]), {"DL − QUICR": outcome})
    text = (f"sensitivity: DL {m.of(states, 'dl').mean():.3f}, QUICR {m.of(states, scheme).mean():.3f}; "
            + ci_text("DL", "QUICR", diff) + f" ({above_text(diff)})")
    claim = (f"DL's reward is even more sensitive to the agent's actions than QUICR's (Sec. 4.2) — "
             f"{STATES_OF[states]}; {STATE}; {counterfactual}")
    return claim, text + (f"; {why}" if why else ""), word


def dl_not_aligned_row(m: Mechanism, states: str) -> tuple[str, str, str]:
    """"[dl_t is] not being aligned with the system level goals": DL's alignment below the line."""
    outcome, _ = _line_outcome(m.of(states, "dl", "alignment"), curves.ALIGNED)
    word, why = decide(lambda o: verdict(o["not aligned"]), {"not aligned": None if outcome is None else not outcome})
    text = (_property_text("DL's alignment", m.of(states, "dl", "alignment"), curves.ALIGNED, "below")
            + f"; at the last step {np.nanmean(m.of(states, 'dl', 'alignment_last_step')):.3f}")
    claim = f"DL's reward is not aligned with the system goal (Sec. 4.2) — {STATES_OF[states]}; {STATE}"
    return claim, text + (f"; {why}" if why else ""), word


def claim_rows(m: Mechanism) -> list[tuple[str, str, str]]:
    """Every row of the part, in the seed's order: Q's influence, QUICR's two properties, DL's two."""
    rows = [little_influence_row(m, states) for states in ("random", "q")]
    for scheme, counterfactual in READINGS:
        rows += [aligned_and_sensitive_row(m, states, scheme, counterfactual) for states in ("random", scheme)]
    for scheme, counterfactual in READINGS:
        rows += [dl_more_sensitive_row(m, states, scheme, counterfactual) for states in ("random", "dl", scheme)]
    rows += [dl_not_aligned_row(m, states) for states in ("random", "dl")]
    return rows


def summary_table(m: Mechanism) -> pd.DataFrame:
    """Mean alignment, alignment at the last step and sensitivity of each scheme on each source of states."""
    rows = []
    for states in ("random", *POLICIES):
        for scheme in ("global", "local", "quicr", "quicr_episode", "dl"):
            rows.append({"states of": states, "scheme": scheme,
                         "alignment": m.of(states, scheme, "alignment").mean(),
                         # nanmean: a seed whose sampled deviations at the last step never moved G has none.
                         "at the last step": np.nanmean(m.of(states, scheme, "alignment_last_step")),
                         "sensitivity": m.of(states, scheme).mean()})
    return pd.DataFrame(rows)


#: The x labels of :func:`sensitivity_figure`, one per scheme, short enough to sit side by side.
SCHEME_TICKS = {"global": "Q\n(global)", "local": "Local Q", "quicr": "QUICR\n(variant)",
                "quicr_episode": "QUICR\n(seed's definition)", "dl": "DL"}


def sensitivity_figure(m: Mechanism):
    """Sensitivity of each scheme (log scale) on each source of states, mean and 95 % CI over seeds; each learned
    policy's bars in that learner's colour (``plots.COLORS``), random agents' in grey."""
    from quicr_traffic import plots

    plt = pyplot()
    sources = ("random", *POLICIES)
    fig, ax = plt.subplots(figsize=(9.0, 4.2))
    width = 0.8 / len(sources)
    for k, states in enumerate(sources):
        means, errors = [], [[], []]
        for scheme in SCHEME_TICKS:
            diff = _above_level(m.of(states, scheme), 0.0)
            means.append(diff[0])
            errors[0].append(diff[0] - diff[1])
            errors[1].append(diff[2] - diff[0])
        ax.bar(np.arange(len(SCHEME_TICKS)) + (k - (len(sources) - 1) / 2) * width, means, width, yerr=errors,
               label=STATES_OF[states], capsize=2, color=plots.COLORS.get(states, "#999999"),
               hatch=plots.HATCHES.get(states, ""), edgecolor="white", linewidth=0.3)
    ax.axhline(SENSITIVE, color="black", linestyle="--", linewidth=0.8)
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(SCHEME_TICKS)), list(SCHEME_TICKS.values()), fontsize=8)
    ax.set_xlabel("reward whose sensitivity is measured")
    ax.set_ylabel("sensitivity (own / others' |Δ return|)")
    ax.legend(title="states sampled", fontsize=7, title_fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.22),
              ncol=3, frameon=False)
    fig.tight_layout()
    return fig


def part(report, problem: GridProblem, s: Scenario, quick: bool) -> int:
    """Part 2.7: the seed's Sec. 4.2 mechanism sentences on Fig. 3's problem (:mod:`analysis.grid_mechanism`).
    Returns the number of claim rows it printed."""
    seeds, episodes, samples = MECHANISM_RUNS[quick]
    m = measure_mechanism(problem, s.learning_config(), s.learning.seed, seeds, episodes, samples)
    report.add(subtitle("gridworld", "Alignment and sensitivity: the seed's Sec. 4.2 mechanism", 7), "")
    report.add(
        "The seed gives its rewards as the cause of Fig. 3: Q's agents have \"little influence on the value of [their] reward\", "
        "QUICR's reward is \"both aligned to the system goal and also highly sensitive to the agent's actions\", and "
        "DL's dl_t is \"even more sensitive to the agent's actions than the d reward, but not being aligned with the "
        "system level goals\". Measured here on Fig. 3's problem (Edge, 40 agents, 20×20, T = 20, state (step, "
        f"square); with the square alone the setting is not testable, {section_number('gridworld', 1)}), as section "
        f"{section_number('alignment')} measures them on traffic, with an agent's reward read as its episode return "
        "(the grid world pays at every step; `quicr_traffic/grid_alignment.py`): a deviation changes one agent's move "
        "at one random step and replays its later moves; *alignment* is the share of deviations (with ΔG ≠ 0) that "
        "move the agent's return with the sign of ΔG, *sensitivity* the mean |Δ return| from the agent's own "
        "deviation over that from every other agent's deviating once. "
        f"{seeds} seeds × {episodes} episodes per policy (Fig. 3's scenario, seed and budget, with {seeds} of its "
        f"{s.learning.seeds} seeds; trained here), "
        f"{samples} sampled episodes per seed and source of states, one own and one others' deviation per (episode, "
        "agent). QUICR's reward is read with both counterfactuals: the agent removed at the current step only (this "
        "package's variant, `quicr`) and for the whole episode (the seed's definition, `quicr_episode`, whose "
        "alignment is 1 by construction: its return is G − G₋ᵢ).", "", MECHANISM_RULE, "")
    report.table(summary_table(m))
    report.figure(sensitivity_figure(m), "grid_sensitivity.png",
                  f"Grid world, Fig. 3's problem: sensitivity of each reward (own over others' mean |Δ return|, log "
                  f"scale) on the states of uniformly random agents and of each learned policy, mean and 95 % CI over "
                  f"{seeds} seeds; dashed: 1, own deviation and every other agent's weighing the same")
    rows = claim_rows(m)
    if not curves.enough(seeds, episodes, FIGURE_BUDGET["grid_edge_40"]):
        report.add(f"Rule 1: {seeds} seeds × {episodes} episodes is below {curves.MIN_SEEDS} seeds × "
                   f"{FIGURE_BUDGET['grid_edge_40']} episodes, so these claims get **no verdict**; the numbers are "
                   "descriptive.", "")
        rows = [(claim, measured, curves.NO_VERDICT) for claim, measured, _ in rows]
    report.table(pd.DataFrame(rows, columns=["seed's claim", "measured here", "verdict"]))
    return len(rows)
