"""Plots of a study's table: success maps over two parameters, settling-time distributions.

They only read the rows of ``results.csv`` (:func:`wbc.sweep.store.read_table` gives them back
from the file), never a run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; never opens a window

import matplotlib.pyplot as plt
import numpy as np

from wbc.sweep.study import StudySpec

SETTLING = "worst.settling_time_max_s"


def layout(spec: StudySpec) -> tuple[str, str | None, str | None]:
    """The plots' axes (x, y, by): those of ``plots``, the others taken in order.

    The candidates are the parameters, then 'scenario' (a study of several) and 'seed' (a study
    with seeds): x is the first free one, y the next, ``by`` (one panel, or one settling box, per
    value) the next parameter or 'scenario'.
    """
    names = [p.name for p in spec.parameters]
    if len(spec.scenarios) > 1:
        names.append("scenario")
    given = {spec.plots.x, spec.plots.y, spec.plots.by} - {None}
    free = [n for n in names if n not in given]
    x = spec.plots.x or (free.pop(0) if free else "seed")
    y = spec.plots.y or (free.pop(0) if free else None)
    by = spec.plots.by or (free.pop(0) if free else None)
    return x, y, by


def group_axis(spec: StudySpec) -> str | None:
    """The column the plots split by (see :func:`layout`)."""
    return layout(spec)[2]


def _ordered(rows: Sequence[Mapping[str, Any]], col: str | None) -> list[Any]:
    """The distinct values of a column, in table order."""
    seen: list[Any] = []
    for r in rows:
        v = r.get(col) if col else None
        if v not in seen:
            seen.append(v)
    return seen


def _text(v: Any, width: int = 20) -> str:
    """A tick label: numbers in their shortest form, long names wrapped at their '_'."""
    if isinstance(v, float):
        return format(v, "g")
    lines = [""]
    for part in str(v).split("_"):
        if lines[-1] and len(lines[-1]) + 1 + len(part) > width:
            lines[-1] += "_"
            lines.append(part)
        else:
            lines[-1] = f"{lines[-1]}_{part}" if lines[-1] else part
    return "\n".join(lines)


Cell = tuple[int, int, int] | None  # (successes, variants, failed runs), None: no variant


def success_fractions(
    rows: Sequence[Mapping[str, Any]], spec: StudySpec
) -> dict[Any, tuple[list[Any], list[Any], np.ndarray, list[list[Cell]]]]:
    """Per group: the x values, the y values, the success fraction and the counts of each cell.

    A cell holds every variant with its x and y values (all seeds, all other parameters); the
    fraction is of those that succeeded (complete run, every criterion of ``success`` met), NaN
    where no variant has these values. The x and y values are those of the whole table, so every
    panel has the same axes.
    """
    x, y, by = layout(spec)
    xs, ys = _ordered(rows, x), _ordered(rows, y)
    out = {}
    for g in _ordered(rows, by):
        frac = np.full((len(ys), len(xs)), np.nan)
        counts: list[list[Cell]] = [[None] * len(xs) for _ in ys]
        for yi, yv in enumerate(ys):
            for xi, xv in enumerate(xs):
                cell = [
                    r
                    for r in rows
                    if (by is None or r.get(by) == g)
                    and r.get(x) == xv
                    and (y is None or r.get(y) == yv)
                ]
                if cell:
                    ok = sum(bool(r["success"]) for r in cell)
                    bad = sum(r["status"] != "ok" for r in cell)
                    frac[yi, xi] = ok / len(cell)
                    counts[yi][xi] = (ok, len(cell), bad)
        out[g] = (xs, ys, frac, counts)
    return out


def plot_success_map(rows: Sequence[Mapping[str, Any]], spec: StudySpec, path: Path) -> Path:
    """The success fraction over two axes, one panel per group (:func:`success_fractions`).

    Each cell says "successes/variants", and how many runs failed (aborted, invalid, error,
    crashed) if any did. Writes a PNG.
    """
    x, y, by = layout(spec)
    maps = success_fractions(rows, spec)
    n = len(maps)
    xs, ys = _ordered(rows, x), _ordered(rows, y)
    cols = 1 if len(ys) == 1 or len(xs) > 12 else min(n, 3)  # a wide map: panels one above another
    nrows = math.ceil(n / cols)
    w = max(3.2, 0.55 * len(xs) + 1.6)
    h = max(2.0, 0.5 * len(ys) + 1.4)
    fig, axes = plt.subplots(
        nrows,
        cols,
        figsize=(w * cols + 1.2, (h + 0.5) * nrows + 0.6),
        squeeze=False,
        sharey=True,
        gridspec_kw={"hspace": 0.7},
    )
    cmap = plt.get_cmap("RdYlGn").with_extremes(bad="#dddddd")  # grey: no variant there
    image = None
    for gi, (g, (xs, ys, frac, counts)) in enumerate(maps.items()):
        ax = axes[gi // cols, gi % cols]
        for yi, row in enumerate(counts):
            for xi, cell in enumerate(row):
                if cell is not None:
                    ok, total, bad = cell
                    label = f"{ok}/{total}" + (f"\n{bad} failed" if bad else "")
                    ax.text(xi, yi, label, ha="center", va="center", fontsize=7)
        image = ax.imshow(np.ma.masked_invalid(frac), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
        ax.set_xticks(range(len(xs)), [_text(v) for v in xs], rotation=45 if len(xs) > 8 else 0)
        ax.set_yticks(range(len(ys)), [_text(v) for v in ys] if y else [""])
        ax.set_xlabel(x)
        if gi % cols == 0 and y:
            ax.set_ylabel(y)
        if by is not None:
            ax.set_title(f"{by} = {_text(g, width=200)}", fontsize=10)
    for gi in range(n, nrows * cols):
        axes[gi // cols, gi % cols].set_axis_off()
    criteria = ", ".join(f"{m} ≤ {v:g}" for m, v in spec.success.items()) or "run complete"
    fig.suptitle(
        f"{spec.name}: fraction of variants that succeed ({criteria})", fontsize=10, y=1.04
    )
    if image is not None:
        fig.colorbar(image, ax=axes.ravel().tolist(), shrink=0.8, label="success fraction")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_settling(rows: Sequence[Mapping[str, Any]], spec: StudySpec, path: Path) -> Path:
    """Distribution of the slowest settling time of each run, per group; writes a PNG.

    One box (quartiles, whiskers at 1.5 IQR) with every run as a dot, over the runs that
    completed and settled every step; above it, how many runs never settled a step and how many
    failed. The dashed line is the success bound, if the study has one.
    """
    by = group_axis(spec)
    groups = _ordered(rows, by)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.3 * len(groups) + 2.0), 3.8))
    data, notes = [], []
    for g in groups:
        mine = [r for r in rows if by is None or r.get(by) == g]
        vals = [r.get(SETTLING) for r in mine if r["status"] == "ok"]
        finite = [float(v) for v in vals if isinstance(v, int | float) and math.isfinite(v)]
        never = sum(isinstance(v, float) and math.isinf(v) for v in vals)
        failed = sum(r["status"] != "ok" for r in mine)
        data.append(finite)
        notes.append(f"{never} never settled\n{failed} failed")
    pos = np.arange(1, len(groups) + 1)
    filled = [d if d else [np.nan] for d in data]
    ax.boxplot(filled, positions=pos, widths=0.5, showfliers=False)
    rng = np.random.default_rng(0)  # the same jitter every time: a plot that does not flicker
    for p, d in zip(pos, data, strict=True):
        if d:
            ax.plot(p + rng.uniform(-0.15, 0.15, len(d)), d, ".", ms=3, alpha=0.5, color="C0")
    bound = spec.success.get("settling_time_max_s")
    if bound is not None:
        ax.axhline(bound, ls="--", color="C3", lw=1, label=f"success bound {bound:g} s")
        ax.legend(loc="lower right", fontsize=8)
    top = max([max(d) for d in data if d] + ([bound] if bound is not None else []), default=1.0)
    for p, note in zip(pos, notes, strict=True):
        ax.text(float(p), top * 1.08, note, ha="center", va="bottom", fontsize=7)
    ax.set_ylim(0.0, top * 1.3)
    ax.set_xticks(pos, [_text(g) for g in groups] if by else ["all runs"])
    ax.set_xlabel(by or "")
    ax.set_ylabel("slowest settling time of a run [s]")
    ax.set_title(f"{spec.name}: settling time (2 % band) over {len(rows)} variants", fontsize=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_study(rows: Sequence[Mapping[str, Any]], spec: StudySpec, out: Path) -> dict[str, Path]:
    """Every plot of a study into ``out``; returns them by kind."""
    written = {"success_map": plot_success_map(rows, spec, Path(out) / "success_map.png")}
    if any(SETTLING in r for r in rows):
        written["settling"] = plot_settling(rows, spec, Path(out) / "settling.png")
    return written
