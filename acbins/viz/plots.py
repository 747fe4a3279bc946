"""The dataset plot of ``acbins stats --plot``: per-bin heatmap and histograms.

Matplotlib's object API with the Agg canvas (no pyplot, no global backend): safe on headless
machines and inside worker processes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def _heatmap(ax: Axes, bins: dict[str, Any]) -> None:
    table = np.asarray(bins["successful_per_bin"], dtype=np.int64)  # (np, ny)
    n_p, n_y = table.shape
    # Edges in degrees, so the axes read as angles: yaw across, pitch down (0 = camera forward).
    im = ax.imshow(
        table,
        cmap="viridis",
        aspect="auto",
        origin="upper",
        extent=(0.0, 360.0, 180.0, 0.0),
        interpolation="nearest",
    )
    ax.figure.colorbar(im, ax=ax, label="successful grasps (summed over views)")
    bin_degree_axes(ax, n_y, n_p)
    empty = len(bins["empty_bins"])
    ax.set_title(f"{bins['spec']}: successful grasps per bin ({empty} of {n_p * n_y} empty)")
    dy, dp = 360.0 / n_y, 180.0 / n_p
    vmax = max(int(table.max()), 1)
    for c_pitch, c_yaw in np.ndindex(n_p, n_y):
        x, y = (c_yaw + 0.5) * dy, (c_pitch + 0.5) * dp
        v = int(table[c_pitch, c_yaw])
        if v == 0:
            ax.text(x, y, "x", ha="center", va="center", color="red", fontsize=9)
        elif n_p * n_y <= 64:
            colour = "black" if v > 0.6 * vmax else "white"
            ax.text(x, y, str(v), ha="center", va="center", color=colour, fontsize=7)


def bin_degree_axes(ax: Axes, n_yaw: int, n_pitch: int) -> None:
    """Axes of a yaw x pitch grid drawn over extent (0, 360, 180, 0) degrees: a tick and a thin
    line on every bin edge, labels (whole degrees where they are whole) on at most ~9 of them,
    so that every labelled tick sits on an edge and every bin is delimited."""
    yaw = np.linspace(0, 360, n_yaw + 1)
    pitch = np.linspace(0, 180, n_pitch + 1)
    ax.set_xticks(yaw, minor=True)
    ax.set_yticks(pitch, minor=True)
    ax.set_xticks(yaw[:: max(1, -(-n_yaw // 8))])
    ax.set_yticks(pitch[:: max(1, -(-n_pitch // 8))])
    ax.xaxis.set_major_formatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_formatter(lambda v, _: f"{v:g}")
    ax.grid(which="both", color="white", linewidth=0.6, alpha=0.8)
    ax.tick_params(which="minor", length=2)
    ax.set_xlabel(f"yaw (deg; {n_yaw} bins of {360 / n_yaw:g})")
    ax.set_ylabel(f"pitch (deg; {n_pitch} bins of {180 / n_pitch:g})")


def _bar_histogram(ax: Axes, counts: list[int], edges: list[float], **kw: Any) -> None:
    e = np.asarray(edges, dtype=np.float64)
    ax.bar(e[:-1], counts, width=np.diff(e), align="edge", edgecolor="black", **kw)


def plot_stats(stats: dict[str, Any], out: str | Path, *, dpi: int = 100) -> Path:
    """Write ``stats`` (from :func:`acbins.store.stats.compute_stats`) as a PNG at ``out``:
    the per-bin heatmap of successful grasps (if a labelled resolution is in ``stats``), the
    histogram of points per view and of bins with grasps per view. Returns the path."""
    out = Path(out)
    bins = stats.get("bins")
    has_bins = bool(bins and bins.get("labelled"))
    fig = Figure(figsize=(16 if has_bins else 11, 4.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3 if has_bins else 2, squeeze=True)
    k = 0
    if has_bins:
        _heatmap(axes[0], bins)
        k = 1

    views = stats["views"]
    h = views["points_histogram"]
    ax = axes[k]
    counts = list(h["counts"])
    full = int(views.get("full", 0))
    n_max = views.get("points_max", h["edges"][-1])
    if counts:
        counts[-1] -= full  # the capped views get a bar of their own
    _bar_histogram(ax, counts, h["edges"], color="tab:blue", label="fewer points than asked")
    width = np.diff(h["edges"])[-1] if len(h["edges"]) > 1 else 1.0
    ax.bar([h["edges"][-1] + 0.5 * width], [full], width=width, color="tab:green",
           edgecolor="black", label=f"full: {n_max:g} points (the cap)")  # fmt: skip
    ax.set_xlabel("points in the view")
    ax.set_ylabel("views")
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.legend(fontsize=8, loc="upper left")
    med = views["points"]["median"]
    ax.set_title(
        f"points per view ({views['total']} views, {full} full, {views['empty']} empty"
        + (f", median {med:g})" if med is not None else ")")
    )

    ax = axes[k + 1]
    if has_bins:
        bpv = bins["bins_per_view"]
        hist = bpv["histogram"]
        _bar_histogram(ax, hist, list(np.arange(len(hist) + 1) - 0.5), color="tab:orange")
        ax.set_xlabel(f"bins of {bins['spec']} with successful grasps")
        ax.set_ylabel("views with points")
        ax.set_title(f"bins per view (median {bpv['median']})")
    else:
        g = stats["grasps"]
        frac = g["success_fraction"]
        ax.bar(
            ["successful", "failed"],
            [g["successful"], g["total"] - g["successful"]],
            color=["tab:green", "tab:red"],
        )
        ax.set_ylabel("grasps")
        pct = "n/a" if frac is None or math.isnan(frac) else f"{100 * frac:.1f}%"
        ax.set_title(f"grasps of done objects ({pct} successful)")
    o = stats["objects"]
    fig.suptitle(
        f"{Path(stats['store']).name}: {o['done']} of {o['total']} objects done, "
        f"{o['failed']} failed, {o['pending']} pending"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out
