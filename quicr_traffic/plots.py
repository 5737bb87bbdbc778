"""Figures drawn from the tidy tables alone (``episodes.csv``, ``summary.csv``).

Small functions that take a DataFrame and return a matplotlib Figure, so a user
can restyle any of them; ``save`` writes PNG (and SVG on request). matplotlib
is imported inside the functions, through its object API: each figure is drawn on an
Agg canvas of its own, pyplot is not imported, and no backend is chosen for the process.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from quicr_traffic.errors import ConfigError

#: One colour per algorithm, the same in every figure: the colour-blind-safe Okabe-Ito palette.
COLORS: Final = {"q": "#0072B2", "local": "#D55E00", "quicr": "#009E73", "dl": "#E69F00", "per_driver": "#CC79A7",
                  "quicr_episode": "#56B4E9"}
LABELS: Final = {"q": "Q (global)", "local": "Local Q", "quicr": "QUICR", "dl": "DL", "per_driver": "per_driver",
                  "quicr_episode": "QUICR, agent removed for the episode"}
#: Line styles: learners whose curves coincide (local Q and QUICR early on, DL) stay apart.
LINESTYLES: Final = {"q": "-", "local": "--", "quicr": "-", "dl": "-.", "per_driver": ":", "quicr_episode": ":"}
#: Bar hatches, so that learners stay apart in print and for colour-blind readers.
HATCHES: Final = {"q": "", "local": "//", "quicr": "", "dl": "..", "per_driver": "xx", "quicr_episode": "\\\\"}


def _subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], **options):
    """``(figure, axes)`` as ``pyplot.subplots`` makes them, on an Agg canvas of its own.

    matplotlib's object API: pyplot is never imported (its import, a second of a short run's
    start-up, is mostly machinery for windows), no backend is chosen for the whole process, and
    the figure is in no global registry (nothing to close; it goes when its last reference does).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **options)


def _colormap(name: str):
    import matplotlib

    return matplotlib.colormaps[name]


def default_window(episodes: int) -> int:
    """The smoothing window of every learning curve: 2 % of the episodes, at least 5."""
    return max(5, episodes // 50)


def _axes_of(frame: pd.DataFrame) -> list[str]:
    from quicr_traffic.tables import axis_columns

    return axis_columns(frame)


def _rows_at(frame: pd.DataFrame, keys: list[str], values: tuple) -> pd.DataFrame:
    """The rows whose ``keys`` columns equal ``values``."""
    mask = np.ones(len(frame), dtype=bool)
    for key, value in zip(keys, values):
        mask &= (frame[key] == value).to_numpy()
    return frame[mask]


def _point_text(axes: list[str], values: tuple) -> str:
    from quicr_traffic.tables import point_label

    return point_label(tuple(zip(axes, values)))


def smoothed_curves(episodes: pd.DataFrame, *, window: int | None = None) -> pd.DataFrame:
    """Per (model, algorithm, drivers, swept axes, episode): mean and σ over seeds of the smoothed performance.

    Each seed's curve is first smoothed with a *trailing* running mean of
    ``window`` episodes (default :func:`default_window`): the value at episode
    ``e`` uses episodes ``e - window + 1 .. e`` only, so no curve looks ahead.
    """
    from quicr_traffic.tables import training_rows

    episodes = training_rows(episodes)
    keys = ["model", "algorithm", "drivers", *_axes_of(episodes)]
    n_episodes = int(episodes["episode"].max()) + 1
    window = window or default_window(n_episodes)
    frame = episodes.sort_values([*keys, "seed", "episode"])
    smooth = (
        frame.groupby([*keys, "seed"])["performance"]
        .transform(lambda s: s.rolling(window, min_periods=1).mean())
    )
    frame = frame.assign(smooth=smooth.to_numpy())
    stats = frame.groupby([*keys, "episode"])["smooth"].agg(["mean", "std"]).reset_index()
    return stats.fillna({"std": 0.0})


def performance_label(models, *, final: bool = False) -> str:
    """The y label of ``performance`` for rows of these ``models``: the grid world divides by an
    upper bound, not an optimum, and on SUMO ``performance`` is the lane model's ``G / G*`` (SUMO's
    own score is ``measured_utility / measured_optimum``)."""
    prefix = "final " if final else ""
    kinds = set(models)
    if kinds == {"gridworld"}:
        return f"{prefix}performance  G / bound"
    if kinds == {"sumo"}:
        return f"{prefix}lane model's  G / G*"
    return f"{prefix}performance  G / G*"


def learning_curves(episodes: pd.DataFrame, *, title: str | None = None, window: int | None = None,
                    ylabel: str | None = None, random_level: float | dict | None = None):
    """Performance (G / G*) vs episode, mean ± σ over seeds, one panel per (model, drivers, sweep point).

    Curves are trailing running means (:func:`smoothed_curves`); the band is ± one
    σ over seeds of the smoothed curves. In a swept study the panels of one row
    differ in the last swept axis. Greedy evaluation rows, where there are any,
    are drawn as markers: the mean over seeds and greedy episodes at each
    evaluation point. ``random_level`` (one value, or one per driver count) is
    drawn as a dashed line. The legend sits outside the data, right of the panels. ``ylabel``
    defaults to :func:`performance_label` of the rows' models. Episode ticks are whole numbers.
    """
    from matplotlib.ticker import MaxNLocator

    from quicr_traffic.tables import evaluation_rows, training_rows

    ylabel = ylabel or performance_label(episodes["model"])
    window = window or default_window(int(training_rows(episodes)["episode"].max()) + 1)
    stats = smoothed_curves(episodes, window=window)
    axes_names = _axes_of(stats)
    keys = ["model", "drivers", *axes_names]
    greedy = evaluation_rows(episodes).groupby(["model", "algorithm", "drivers", *axes_names, "episode"])[
        "performance"].mean()
    panels = sorted(stats.groupby(keys).groups)
    last = stats[axes_names[-1]].nunique() if axes_names else 0
    cols = last if 1 < last <= 4 else min(3, len(panels))
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = _subplots(rows, cols, figsize=(5.2 * cols + 2.4, 3.8 * rows), squeeze=False, sharey=True)
    for ax, values in zip(axes.flat, panels):
        model, drivers = values[:2]
        panel = _rows_at(stats, keys, values)
        for algorithm, curve in panel.groupby("algorithm"):
            color = COLORS.get(algorithm)
            ax.plot(curve["episode"], curve["mean"], color=color, label=LABELS.get(algorithm, algorithm), lw=1.6,
                    ls=LINESTYLES.get(algorithm, "-"))
            ax.fill_between(curve["episode"], curve["mean"] - curve["std"], curve["mean"] + curve["std"],
                            color=color, alpha=0.18, lw=0)
            index = (model, algorithm, drivers, *values[2:])
            if index in greedy.index.droplevel("episode"):
                points = greedy.loc[index]
                ax.plot(points.index, points.to_numpy(), "o", color=color, ms=4, mec="black", mew=0.5,
                        label=f"{LABELS.get(algorithm, algorithm)}, greedy (ε = 0)")
        level = random_level.get(drivers) if isinstance(random_level, dict) else random_level
        if level is not None:
            ax.axhline(level, color="0.3", ls="--", lw=1.0, label="random allocation")
        if len(panels) > 1:
            point = f"\n{_point_text(axes_names, values[2:])}" if axes_names else ""
            ax.set_title(f"{drivers} {_agent_noun(model)}{point}", fontsize=10)
        ax.set_xlabel(f"episode  (trailing mean over {window} episodes)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # a 5-episode run has no episode 2.5
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    # One entry per learner over every panel: a learner that runs in a later panel only still gets one.
    entries: dict[str, object] = {}
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    fig.legend(list(entries.values()), list(entries), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8,
               frameon=False)
    fig.suptitle(title or ", ".join(f"{m}, {d} {'agents' if m == 'gridworld' else 'drivers'}" for m, d, *_ in panels[:1]))
    fig.tight_layout()
    return fig


def scaling(summary: pd.DataFrame, *, title: str | None = None, random_level: dict | None = None):
    """Final performance vs number of drivers, mean ± σ over seeds, per algorithm; dashed: the random level.

    A swept study gets one panel per sweep point (same y scale), titled by its values.
    """
    axes_names = _axes_of(summary)
    if not axes_names:
        fig, ax = _subplots(figsize=(7.6, 4.2))
        _scaling_panel(ax, summary, random_level)
        ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
        if title:
            ax.set_title(title)
        fig.tight_layout()
        return fig
    points = sorted(values for values, _ in summary.groupby(axes_names))  # tuples, even for one axis
    last = summary[axes_names[-1]].nunique()
    cols = last if 1 < last <= 4 else min(3, len(points))
    rows = int(np.ceil(len(points) / cols))
    fig, axes = _subplots(rows, cols, figsize=(5.2 * cols + 2.4, 3.9 * rows), squeeze=False, sharey=True)
    for ax, values in zip(axes.flat, points):
        _scaling_panel(ax, _rows_at(summary, axes_names, values), random_level)
        ax.set_title(_point_text(axes_names, values), fontsize=10)
    for ax in list(axes.flat)[len(points):]:
        ax.set_visible(False)
    fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.0, 0.5),
               fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _scaling_panel(ax, summary: pd.DataFrame, random_level: dict | None = None) -> None:
    for (model, algorithm), rows in summary.groupby(["model", "algorithm"]):
        rows = rows.sort_values("drivers")
        alone = model in ("abstract", "gridworld")  # the grid world is never drawn beside a traffic model
        style = "-" if alone else "--"
        ax.errorbar(rows["drivers"], rows["final_performance_mean"], yerr=rows["final_performance_std"],
                    color=COLORS.get(algorithm), ls=style, marker="o", capsize=3,
                    label=f"{LABELS.get(algorithm, algorithm)}" + ("" if alone else f" ({model})"))
    if random_level:
        x = sorted(random_level)
        ax.plot(x, [random_level[d] for d in x], color="0.3", ls="--", lw=1.0, label="random allocation")
    ax.set_xlabel("agents" if set(summary["model"]) == {"gridworld"} else "drivers")
    ax.set_ylabel(performance_label(summary["model"], final=True))
    ax.grid(alpha=0.3)


#: Axis labels of the sweep figure.
AXIS_LABELS: Final = {"epsilon": "exploration  ε", "alpha": "learning rate  α", "horizon": "horizon  T (steps)"}


def sweep(summary: pd.DataFrame, *, title: str | None = None):
    """Final performance against each swept axis, mean ± σ over seeds, one line per algorithm.

    One row of panels per swept axis, its values on x; the panels of a row differ in
    (model, drivers) and the values of the other swept axes, named in their titles.

    Raises:
        ValueError: the summary has no sweep-axis column.
    """
    axes_names = _axes_of(summary)
    if not axes_names:
        raise ValueError("sweep: the summary has no swept axis (epsilon, alpha or horizon column)")
    layout = []
    for axis in axes_names:
        others = ["model", "drivers", *(a for a in axes_names if a != axis)]
        layout.append((axis, others, sorted(summary.groupby(others).groups)))
    cols = max(len(groups) for _, _, groups in layout)
    fig, grid = _subplots(len(layout), cols, figsize=(4.8 * cols, 3.6 * len(layout)), squeeze=False, sharey=True)
    for row, (axis, others, groups) in enumerate(layout):
        for ax, values in zip(grid[row], groups):
            panel = _rows_at(summary, others, values)
            for algorithm, rows in panel.groupby("algorithm"):
                rows = rows.sort_values(axis)
                ax.errorbar(rows[axis], rows["final_performance_mean"], yerr=rows["final_performance_std"],
                            color=COLORS.get(algorithm), marker="o", capsize=3, label=LABELS.get(algorithm, algorithm))
            model, drivers = values[:2]
            fixed = _point_text(others[2:], values[2:])
            ax.set_title(f"{model}, {drivers} {_agent_noun(model)}"
                         + (f", {fixed}" if fixed else ""), fontsize=10)
            ax.set_xlabel(AXIS_LABELS[axis])
            ax.grid(alpha=0.3)
        for ax in grid[row][len(groups):]:
            ax.set_visible(False)
        grid[row][0].set_ylabel(performance_label(summary["model"], final=True))
    grid[0][0].legend(fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


#: Resolution of every PNG this module writes (and of the envs' snapshot frames), dots per inch.
SAVE_DPI: Final = 200


def save(fig, path: Path, *, svg: bool = False, dpi: int = SAVE_DPI) -> list[Path]:
    """Write a figure as PNG at ``dpi`` (and SVG), then close it; returns the paths written.

    A figure of pyplot's (a restyled one) is closed in pyplot; this module's own are in no
    registry and need no closing, and pyplot is not imported for them.
    """
    import sys

    path = Path(path)
    written = [path.with_suffix(".png")]
    _save_replacing(fig, written[0], dpi=dpi, bbox_inches="tight")
    if svg:
        written.append(path.with_suffix(".svg"))
        _save_replacing(fig, written[1], bbox_inches="tight")
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None:
        pyplot.close(fig)
    return written


def _save_replacing(fig, path: Path, **options) -> None:
    """Draw into a temporary file beside ``path``, then rename it over ``path``.

    A figure's name that is a link (to a user's file outside the results folder) is replaced
    by the new file, never written through; a half-drawn figure is never left under its name.
    """
    import os

    from quicr_traffic.safe_io import temporary_name

    tmp = temporary_name(path)
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
        fig.savefig(tmp, format=path.suffix.lstrip("."), **options)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def standard_figures(
    episodes: pd.DataFrame, summary: pd.DataFrame, out: Path, *, title: str | None = None, svg: bool = False
) -> list[Path]:
    """The figures a results directory gets: learning curves, scaling for a sweep over drivers, and
    ``sweep`` (final performance against each axis) for a sweep over epsilon, alpha or horizon."""
    written = save(learning_curves(episodes, title=title), Path(out) / "learning_curves.png", svg=svg)
    measured = measured_performance(episodes)
    if measured is not None:
        written += save(learning_curves(measured, title=title, ylabel="SUMO: measured / reference"),
                        Path(out) / "measured_curves.png", svg=svg)
    if summary["drivers"].nunique() > 1:
        written += save(scaling(summary, title=title), Path(out) / "scaling.png", svg=svg)
    if _axes_of(summary):
        written += save(sweep(summary, title=title), Path(out) / "sweep.png", svg=svg)
    return written


def occupancy_against_capacity(occupancy: pd.DataFrame, *, title: str | None = None):
    """Final drivers per road over its capacity, one bar group per road, the optimum as a marker.

    Args:
        occupancy: rows of :func:`quicr_traffic.analyze.analyze` for one driver count
            (columns ``algorithm, road, weight, capacity, final_k, optimum_k``).
    """
    algorithms = sorted(occupancy["algorithm"].unique())
    roads = np.sort(occupancy["road"].unique())
    # A calibrated road set has no capacities (NaN): its bars are plain counts.
    per_capacity = bool(occupancy["capacity"].notna().all())
    fig, ax = _subplots(figsize=(max(6.0, 0.9 * roads.size + 2), 4.0))
    width = 0.8 / max(1, len(algorithms))
    for i, algorithm in enumerate(algorithms):
        rows = occupancy[occupancy["algorithm"] == algorithm].groupby("road")[["final_k", "capacity"]].mean()
        height = rows["final_k"] / rows["capacity"] if per_capacity else rows["final_k"]
        ax.bar(roads - 0.4 + (i + 0.5) * width, height, width, color=COLORS.get(algorithm),
               label=LABELS.get(algorithm, algorithm), hatch=HATCHES.get(algorithm, ""))
    first = occupancy.drop_duplicates("road").set_index("road").loc[roads]
    optimum = first["optimum_k"] / first["capacity"] if per_capacity else first["optimum_k"]
    ax.plot(roads, optimum, "k_", markersize=22, mew=2, label="optimum")
    if per_capacity:
        ax.axhline(1.0, color="grey", ls=":", lw=1)
        labels = [f"{j}\nw={w:g}\nc={c:.3g}" for j, w, c in zip(roads, first["weight"], first["capacity"])]
        ax.set_ylabel("final drivers / capacity  k_j / c_j")
    else:
        labels = [f"{j}\nw={w:g}" for j, w in zip(roads, first["weight"])]
        ax.set_ylabel("final drivers  k_j  (calibrated lane speeds)")
    ax.set_xticks(roads, labels, fontsize=8)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=9)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def measured_performance(episodes: pd.DataFrame) -> pd.DataFrame | None:
    """The SUMO-ring rows with ``performance`` replaced by measured / measured optimum (None if none)."""
    if "measured_utility" not in episodes or episodes["measured_utility"].isna().all():
        return None
    rows = episodes.dropna(subset=["measured_utility"])
    return rows.assign(performance=rows["measured_utility"] / rows["measured_optimum"])


def fundamental_diagram(samples: pd.DataFrame, table: pd.DataFrame, fit: pd.DataFrame, *, title: str | None = None):
    """Speed-density and flow-density per lane of a ring calibration, samples and the fitted ``v̂``.

    One row of two panels per driver count (its own ring). Each lane has a colour of its own,
    and a line style by its speed limit (lanes of one limit differ by colour); the legend
    gives each lane's R² of the fitted speed. Flow is the traffic engineer's q = ρ·v in
    vehicles per hour (``k·v / lap · 3600``).
    """
    counts = sorted(samples["drivers"].unique())
    fig, axes = _subplots(len(counts), 2, figsize=(11.0, 3.9 * len(counts)), squeeze=False)
    cmap = _colormap("tab10")
    styles = ("-", "--", ":")
    for row, n in enumerate(counts):
        lap = float(fit[fit["drivers"] == n]["lap_m"].iloc[0])
        limits = fit[fit["drivers"] == n].set_index("lane")["speed_limit"]
        style_of = {limit: styles[i % len(styles)] for i, limit in enumerate(sorted(limits.unique()))}
        for lane, rows in samples[samples["drivers"] == n].groupby("lane"):
            color = cmap(int(lane) % 10)
            curve = table[(table["drivers"] == n) & (table["lane"] == lane) & (table["k"] >= 1) & (table["k"] <= n)]
            r2 = float(fit[(fit["drivers"] == n) & (fit["lane"] == lane)]["r2_speed"].iloc[0])
            density = curve["k"] / lap * 1000.0
            line = style_of[limits[lane]]
            axes[row, 0].scatter(rows["density_per_km"], rows["speed"], s=4, color=color, alpha=0.25, lw=0)
            axes[row, 0].plot(density, curve["speed"], color=color, lw=1.3, ls=line,
                              label=f"lane {lane} ({limits[lane]:.0f} m/s) R²={r2:.3f}")
            axes[row, 1].scatter(rows["density_per_km"], rows["flow"] / lap * 3600.0, s=4, color=color, alpha=0.25, lw=0)
            axes[row, 1].plot(density, curve["k"] * curve["speed"] / lap * 3600.0, color=color, lw=1.3, ls=line)
        axes[row, 0].set_ylabel("mean lane speed  v (m/s)")
        axes[row, 1].set_ylabel("lane flow  q = ρ·v (vehicles per hour)")
        for ax in axes[row]:
            ax.set_xlabel(f"density ρ (vehicles per km), ring of {lap:.0f} m, {n} drivers")
            ax.grid(alpha=0.3)
        axes[row, 0].legend(fontsize=7, ncol=1)
    if title:
        fig.suptitle(f"{title}: SUMO fundamental diagram per lane (dots: samples; lines: isotonic fit v̂)")
    fig.tight_layout()
    return fig


def snapshot_figure(frame: pd.DataFrame, *, title: str | None = None):
    """The vehicles of one SUMO episode, lane by position, one panel per decision step.

    Args:
        frame: One episode's rows of a snapshot table (``quicr_traffic.sumo.snapshots``):
            ``step, driver, lane, position, target, refused``.
        title: Figure title.

    Each dot is an agent at the moment of a decision, coloured by driver (the same
    colour in every panel); a thin line points to the lane it asked for, and a red
    cross marks a change SUMO refused (the agent was not on that lane one interval later).
    """
    from matplotlib.lines import Line2D

    steps = sorted(frame["step"].unique())
    lanes = int(max(frame["lane"].max(), frame["target"].max())) + 1
    drivers = int(frame["driver"].max()) + 1
    cmap = _colormap("hsv")
    cols = 3 if len(steps) > 4 else 1
    rows_n = int(np.ceil(len(steps) / cols))
    fig, axes = _subplots(rows_n, cols, figsize=(5.2 * cols if cols > 1 else 11.0, (0.3 * lanes + 0.9) * rows_n + 0.8),
                             sharex=True, sharey=True, squeeze=False)
    flat = list(axes.flat)
    for ax in flat[len(steps):]:
        ax.set_visible(False)
    for ax, step in zip(flat, steps):
        rows = frame[(frame["step"] == step) & frame["position"].notna()]
        x, y = rows["position"].to_numpy(), rows["lane"].to_numpy()
        colors = cmap(rows["driver"].to_numpy() / max(drivers, 1))
        asked = (rows["target"] != rows["lane"]).to_numpy()
        tips = y[asked] + 0.8 * (rows["target"].to_numpy()[asked] - y[asked])
        ax.vlines(x[asked], y[asked], tips, color="0.45", lw=0.8, zorder=1)
        ax.scatter(x, y, c=colors, s=22, edgecolors="k", linewidths=0.3, zorder=2)
        refused = rows["refused"].to_numpy().astype(bool)
        ax.scatter(x[refused], y[refused], marker="x", s=55, color="red", linewidths=1.4, zorder=3)
        ax.set_ylim(-0.6, lanes - 0.4)
        ax.set_yticks(range(lanes))
        ax.tick_params(labelsize=7)
        ax.grid(axis="y", alpha=0.3)
        final = step == steps[-1] and not asked.any()
        ax.set_title("after the last decision" if final else f"decision {step}", fontsize=8, pad=2)
    for ax in axes[-1, :]:
        ax.set_xlabel("position along the route (m)", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("lane (0 = right)", fontsize=8)
    handles = [Line2D([], [], marker="x", color="red", ls="", label="change refused"),
               Line2D([], [], color="0.45", label="lane asked for")]
    fig.legend(handles=handles, loc="upper right", fontsize=8, ncol=2)
    if title:
        fig.suptitle(title, fontsize=10, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.95 if rows_n > 1 else 0.9))
    return fig


def snapshot_figures(out: Path, *, svg: bool = False) -> list[Path]:
    """Draw ``snapshots/<run>-e<episode>.png`` for every snapshot table under ``out/runs``."""
    written: list[Path] = []
    from quicr_traffic.safe_io import is_regular

    for path in sorted((Path(out) / "runs").glob("*.snapshots.csv")):
        if not is_regular(path, follow=False):  # a link, a FIFO or a device: not a table this tool wrote
            continue
        table = pd.read_csv(path)
        stem = path.name[: -len(".snapshots.csv")]
        for episode, frame in table.groupby("episode"):
            (Path(out) / "snapshots").mkdir(exist_ok=True)
            refused = int(frame["refused"].sum())
            fig = snapshot_figure(frame, title=f"{stem}, episode {episode}: agents at each decision, "
                                               f"coloured by driver ({refused} changes refused)")
            written += save(fig, Path(out) / "snapshots" / f"{stem}-e{episode}.png", svg=svg)
    return written


def _agent_noun(model: str) -> str:
    """``drivers`` or ``agents``: what a model's table calls the ``drivers`` column (a model that
    is not registered in this process, e.g. a plug-in's results, is labelled ``agents``)."""
    from quicr_traffic import models

    try:
        return models.get(model).agent_noun
    except ConfigError:
        return "agents"
