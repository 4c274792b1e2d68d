"""Plots of a run, like the paper's figures: forces (Figs. 7, 10, 11) and noise variance (Fig. 8).

Plots only read a :class:`wbc.log.RunLog`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wbc.log import RunLog

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: PNG encoder settings: zlib level 1 (the same pixels as the default 6, encoded faster)
_PNG = {"compress_level": 1}

_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]


def _figure(rows: int, height: float) -> tuple[Figure, Any]:
    """A figure of ``rows`` stacked axes sharing x, drawn by Agg into files only.

    matplotlib is imported here, on the first plot, and without pyplot: no GUI backend, no
    global figure registry to close.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, height))
    FigureCanvasAgg(fig)
    # fixed margins [in] (what a tight layout finds for these labels, without its extra draw)
    fig.subplots_adjust(
        left=1.15 / 10, right=1.0 - 0.12 / 10, top=1.0 - 0.42 / height, bottom=0.5 / height,
        hspace=0.12,
    )  # fmt: skip
    return fig, fig.subplots(rows, 1, sharex=True, squeeze=False)


#: exponent characters as superscripts (what mathtext's ``^{…}`` draws, as plain text)
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def _plain(label: str) -> str:
    r"""A log-axis label of matplotlib's mathtext form as plain text: ``10^{-2}`` → ``10⁻²``.

    The forms are those of ``LogFormatterSciNotation``: ``$\mathdefault{B^{e}}$`` and
    ``$\mathdefault{c\times B^{e}}$`` (empty for an unlabelled tick).
    """
    if not label.startswith("$"):
        return label
    body = label.removeprefix(r"$\mathdefault{").removesuffix("}$")
    body = body.replace(r"\times", "×")
    head, _, exponent = body.partition("^{")
    head = head.replace("-", "−")  # mathtext draws a minus sign
    return head + exponent.removesuffix("}").translate(_SUPERSCRIPT)


def _plain_log_labels(axis: Any) -> None:
    """Label a log axis as matplotlib does (10⁻², 2×10⁻²), as plain text, not mathtext.

    The same formatters a log scale installs, their labels turned into Unicode superscripts:
    drawing mathtext builds its parser and looks up its fonts, which costs more than the rest
    of the figure.
    """
    from matplotlib.ticker import LogFormatterSciNotation

    class PlainSciNotation(LogFormatterSciNotation):
        """``LogFormatterSciNotation`` whose labels are plain text."""

        def __call__(self, x: float, pos: int | None = None) -> str:
            return _plain(super().__call__(x, pos))

    axis.set_major_formatter(PlainSciNotation(10.0))
    axis.set_minor_formatter(PlainSciNotation(10.0, labelOnlyBase=False))


def channel_color(i: int) -> str:
    """The colour of force channel ``i`` (shared with the viewer)."""
    return _COLORS[i % len(_COLORS)]


def plot_forces(log: RunLog, path: str | Path) -> Path:
    """Desired vs measured (and true) force per contact, plus a motion panel; writes a PNG."""
    m = len(log.channels)
    k = len(log.motion_names)
    rows = max(1, m + (1 if k else 0))  # a run with neither still gets a (labelled) figure
    fig, axes = _figure(rows, 2.3 * rows + 0.6)
    if m == 0 and k == 0:
        axes[0, 0].text(0.5, 0.5, "no force channel and no motion task in this run",
                        ha="center", va="center", transform=axes[0, 0].transAxes)  # fmt: skip
    t = log.t
    for i, name in enumerate(log.channels):
        ax = axes[i, 0]
        ax.plot(
            t, log.f_measured[:, i], color=channel_color(i), lw=0.6, alpha=0.45, label="measured"
        )
        # the force the robot really applies (the headline of the metrics), and what the
        # channel's sensor sees of it without noise (a wrist force sum adds the other tip's
        # friction)
        ax.plot(t, log.f_true[:, i], color=channel_color(i), lw=1.4, label="true normal force")
        ax.plot(t, log.f_reading[:, i], color="0.35", lw=0.8, ls=":", label="sensor, noise-free")
        ax.plot(t, log.f_desired[:, i], color="k", lw=1.0, ls="--", label="desired")
        lost = log.contact_lost[:, i]
        if lost.any():
            ax.fill_between(
                t,
                0,
                1,
                where=lost,
                transform=ax.get_xaxis_transform(),
                color="0.85",
                label="contact lost",
            )
        ax.set_ylabel(f"{name}\nf [N]")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower left", fontsize=7, ncol=4)
    if k:
        ax = axes[m, 0]
        for j, name in enumerate(log.motion_names):
            ax.plot(t, log.motion_error[:, j], lw=1.0, label=name)
        ax.set_ylabel("motion error\ne [m, rad]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=7, ncol=min(k, 4))
    axes[-1, 0].set_xlabel("t [s]")
    meta = log.meta
    fig.suptitle(
        f"{meta.get('scenario', '')} — {meta.get('controller', '')} controller, "
        f"{meta.get('robot', '')}",
        fontsize=10,
    )
    path = Path(path)
    fig.savefig(path, dpi=110, pil_kwargs=_PNG)
    return path


def plot_noise(log: RunLog, path: str | Path) -> Path:
    """Estimated measurement-noise variance per contact (like the paper's Fig. 8); a PNG."""
    m = len(log.channels)
    fig, axes = _figure(max(m, 1), 2.0 * max(m, 1) + 0.6)
    if m == 0:
        axes[0, 0].text(0.5, 0.5, "no force channel in this run", ha="center", va="center",
                        transform=axes[0, 0].transAxes)  # fmt: skip
    for i, name in enumerate(log.channels):
        ax = axes[i, 0]
        var = log.noise_variance[:, i]
        if np.all(np.isnan(var)):
            ax.text(
                0.5,
                0.5,
                "this channel's controller does not estimate the noise",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
        else:
            ax.semilogy(log.t, np.maximum(var, 1e-6), color=channel_color(i), lw=1.0)
            _plain_log_labels(ax.yaxis)
        ax.set_ylabel(f"{name}\nR [N²]")
        ax.grid(alpha=0.3, which="both")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{log.meta.get('scenario', '')} — estimated force noise variance", fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=110, pil_kwargs=_PNG)
    return path
