"""One plotting style for the whole course: fixed colours per source, labelled axes with units.

Ground truth is always black, and each sensor or method keeps its colour in every module, so a
reader recognises a curve before reading the legend. Algorithms never plot; notebooks call these.
"""

from __future__ import annotations

from typing import Mapping

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["COLORS", "color", "plot_topview", "plot_errors", "new_axes", "animation_html"]

#: Colour of each source; the keys are what notebooks pass as ``kind``.
COLORS: dict[str, str] = {
    "gt": "#000000",        # ground truth
    "estimate": "#1f77b4",  # a generic estimate
    "wheels": "#ff7f0e",    # wheel odometry
    "imu": "#d62728",       # inertial dead reckoning
    "gnss": "#2ca02c",      # GNSS fixes
    "magnetometer": "#aec7e8",  # compass heading
    "lidar": "#9467bd",     # LiDAR odometry (the course's)
    "kiss-icp": "#8c564b",  # KISS-ICP
    "vo": "#e377c2",        # feature-based visual odometry
    "direct": "#17becf",    # direct visual odometry
    "fusion": "#bcbd22",    # EKF fusion
    "student": "#7f7f7f",   # the reader's own implementation
}


def color(kind: str) -> str:
    """The course colour of ``kind`` (see COLORS); unknown kinds raise a ValueError."""
    try:
        return COLORS[kind]
    except KeyError:
        raise ValueError(f"kind: unknown {kind!r}; use one of {sorted(COLORS)}") from None


def new_axes(ncols: int = 1, width: float = 5.0, height: float = 4.0):
    """A row of ``ncols`` axes with the course's figure size."""
    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, height), squeeze=False)
    return fig, axes[0]


def plot_topview(trajectories: Mapping[str, np.ndarray], ax=None, labels: Mapping[str, str] | None = None,
                 markers: Mapping[str, str] | None = None, title: str | None = None):
    """Top view (x-y, equal axes) of trajectories ``{kind: (N,>=2) positions [m]}``.

    Keys are COLORS kinds; ``labels`` overrides the legend text, ``markers`` draws points (e.g.
    ``{"gnss": "."}`` for sparse fixes) instead of lines.
    """
    if ax is None:
        _, (ax,) = new_axes()
    labels = dict(labels or {})
    markers = dict(markers or {})
    for kind, xy in trajectories.items():
        xy = np.asarray(xy, dtype=float)
        base = kind.split(":")[0]
        style = dict(color=color(base), label=labels.get(kind, kind))
        if kind in markers:
            ax.plot(xy[:, 0], xy[:, 1], markers[kind], ms=3, **style)
        else:
            ax.plot(xy[:, 0], xy[:, 1], "-", lw=2.0 if base == "gt" else 1.4, **style)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return ax


def plot_errors(t: np.ndarray, errors: Mapping[str, np.ndarray], ax=None, ylabel: str = "error [m]",
                xlabel: str = "time [s]", labels: Mapping[str, str] | None = None, title: str | None = None,
                logy: bool = False):
    """Error curves ``{kind: (N,) error}`` over a common abscissa ``t`` (time by default)."""
    if ax is None:
        _, (ax,) = new_axes()
    labels = dict(labels or {})
    for kind, e in errors.items():
        base = kind.split(":")[0]
        ax.plot(t[: len(e)], e, color=color(base), label=labels.get(kind, kind), lw=1.4)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if logy:
        ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return ax


# Unicode glyphs for the buttons of matplotlib's JavaScript animation player, which otherwise
# takes its icons from the Font Awesome stylesheet of a CDN.
_PLAYER_ICONS = {
    "fa fa-minus": "&minus;", "fa fa-fast-backward": "&#x23EE;", "fa fa-step-backward": "&#x23F4;&#x2759;",
    "fa fa-play fa-flip-horizontal": "&#x25C0;", "fa fa-pause": "&#x23F8;", "fa fa-play": "&#x25B6;",
    "fa fa-step-forward": "&#x2759;&#x23F5;", "fa fa-fast-forward": "&#x23ED;", "fa fa-plus": "+",
}


def animation_html(anim) -> str:
    """HTML of a matplotlib animation (``anim.to_jshtml()``) that works offline: the player's
    Font Awesome stylesheet link is dropped and its icons become Unicode glyphs, so the book and
    a notebook without network access show the same controls."""
    import re

    html = anim.to_jshtml()
    html = re.sub(r'<link rel="stylesheet"\s+href="https?://[^"]*font-awesome[^"]*">', "", html)
    for cls, glyph in _PLAYER_ICONS.items():
        html = html.replace(f'<i class="{cls}"></i>', glyph)
    return html
