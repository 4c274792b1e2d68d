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


def _params(spec: StudySpec) -> list[str]:
    return [p.name for p in spec.parameters]


def group_axis(spec: StudySpec) -> str | None:
    """The column the plots split by: ``plots.by``, else the 3rd parameter, else the scenario."""
    if spec.plots.by:
        return spec.plots.by
    names = _params(spec)
    if len(names) >= 3:
        return names[2]
    if len(spec.scenarios) > 1:
        return "scenario"
    return None


def map_axes(spec: StudySpec) -> tuple[str, str | None]:
    """The columns (x) and rows (y) of the success map: ``plots.x``/``y``, else the parameters."""
    taken = {group_axis(spec)}
    free = [n for n in [*_params(spec), "seed", "scenario"] if n not in taken]
    x = spec.plots.x or free[0]
    rest = [n for n in free if n != x]
    y = spec.plots.y or (rest[0] if len(_params(spec)) >= 2 else None)
    return x, y


def _ordered(rows: Sequence[Mapping[str, Any]], col: str | None) -> list[Any]:
    """The distinct values of a column, in table order."""
    seen: list[Any] = []
    for r in rows:
        v = r.get(col) if col else None
        if v not in seen:
            seen.append(v)
    return seen


def _text(v: Any) -> str:
    return format(v, "g") if isinstance(v, float) else str(v)


def plot_success_map(rows: Sequence[Mapping[str, Any]], spec: StudySpec, path: Path) -> Path:
    """Fraction of successful variants over two axes, one panel per group; writes a PNG.

    A cell holds every variant with its x and y values (all seeds, all other parameters): its
    colour is the fraction that succeeded (complete run, every criterion of ``success`` met),
    its text "successes/variants". Cells with failed runs (aborted, invalid, error, crashed)
    say how many.
    """
    by = group_axis(spec)
    x, y = map_axes(spec)
    groups = _ordered(rows, by)
    xs, ys = _ordered(rows, x), _ordered(rows, y)
    n = len(groups)
    cols = min(n, 3)
    nrows = math.ceil(n / cols)
    w = max(3.2, 0.55 * len(xs) + 1.6)
    h = max(2.0, 0.5 * len(ys) + 1.4)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(w * cols + 1.2, h * nrows + 0.6), squeeze=False, sharey=True
    )
    cmap = plt.get_cmap("RdYlGn").copy()
    cmap.set_bad("#dddddd")
    image = None
    for gi, g in enumerate(groups):
        ax = axes[gi // cols, gi % cols]
        frac = np.full((len(ys), len(xs)), np.nan)
        for yi, yv in enumerate(ys):
            for xi, xv in enumerate(xs):
                cell = [
                    r
                    for r in rows
                    if (by is None or r.get(by) == g)
                    and r.get(x) == xv
                    and (y is None or r.get(y) == yv)
                ]
                if not cell:
                    continue
                ok = sum(bool(r["success"]) for r in cell)
                bad = sum(r["status"] != "ok" for r in cell)
                frac[yi, xi] = ok / len(cell)
                label = f"{ok}/{len(cell)}" + (f"\n{bad} failed" if bad else "")
                ax.text(xi, yi, label, ha="center", va="center", fontsize=7)
        image = ax.imshow(np.ma.masked_invalid(frac), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
        ax.set_xticks(range(len(xs)), [_text(v) for v in xs], rotation=45 if len(xs) > 8 else 0)
        ax.set_yticks(range(len(ys)), [_text(v) for v in ys] if y else [""])
        ax.set_xlabel(x)
        if gi % cols == 0 and y:
            ax.set_ylabel(y)
        if by is not None:
            ax.set_title(f"{by} = {_text(g)}", fontsize=10)
    for gi in range(n, nrows * cols):
        axes[gi // cols, gi % cols].set_axis_off()
    criteria = ", ".join(f"{m} ≤ {v:g}" for m, v in spec.success.items()) or "run complete"
    fig.suptitle(f"{spec.name}: fraction of variants that succeed ({criteria})", fontsize=10)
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
        ax.legend(loc="upper right", fontsize=8)
    top = max([max(d) for d in data if d] + ([bound] if bound is not None else []), default=1.0)
    for p, note in zip(pos, notes, strict=True):
        ax.text(p, top * 1.08, note, ha="center", va="bottom", fontsize=7)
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
