"""A sample's network: nodes, intra springs, stable and labile bonds (:func:`draw_sample`);
snapshots side by side (:func:`snapshots_figure`); a movie of one realisation
(:func:`movie`)."""

from __future__ import annotations

import numpy as np

from ..model import Model
from ..state import NetworkState
from .figures import _agg, _Figures


def draw_sample(model: Model, state: NetworkState, ax=None, title: str | None = None,
                show_broken: bool = False):
    """Draw nodes, intra springs (grey), stable bonds (dark) and labile bonds (light).

    ``state`` is one realisation. Returns the matplotlib ``Axes``. Without ``ax`` a new
    pyplot figure is made, so that it shows like any other in the session (inline in
    Jupyter); pyplot picks a non-interactive backend by itself where there is no display.
    """
    from matplotlib.collections import LineCollection

    if np.ndim(state.step) != 0:
        raise ValueError("draw_sample draws one realisation; index the batch first")
    pos = np.asarray(state.positions)
    if ax is None:
        import matplotlib.pyplot as plt

        t = model.topology
        _, ax = plt.subplots(figsize=(min(14, 1.0 + 0.55 * t.cols * 3 / 2),
                                      min(10, 1.0 + 0.55 * t.rows * 3.03 / 2)))
    centre, perim = pos[:, :1, :], pos[:, 1:, :]
    spokes = np.stack([np.broadcast_to(centre, perim.shape), perim], axis=2).reshape(-1, 2, 2)
    ring = np.stack([perim, np.roll(perim, -1, axis=1)], axis=2).reshape(-1, 2, 2)
    ax.add_collection(LineCollection(np.concatenate([spokes, ring]), colors="0.75", lw=0.6))
    b = state.bonds
    pp = pos[:, 1:, :].reshape(-1, 2)
    i, j = np.asarray(b.i), np.asarray(b.j)
    conn = np.asarray(b.connected())
    labile = np.asarray(b.labile)
    segs = np.stack([pp[i], pp[j]], axis=1)
    if show_broken:
        broken = np.asarray(b.occupied) & np.asarray(b.bonded) & ~conn
        ax.add_collection(LineCollection(segs[broken], colors="tab:red", lw=0.5, linestyles=":"))
    ax.add_collection(LineCollection(segs[conn & ~labile], colors="#1f3b73", lw=1.6,
                                     label=f"stable ({int((conn & ~labile).sum())})"))
    ax.add_collection(LineCollection(segs[conn & labile], colors="#7fb3ff", lw=1.6,
                                     label=f"labile ({int((conn & labile).sum())})"))
    ax.plot(pos[..., 0].ravel(), pos[..., 1].ravel(), ".", ms=1.5, color="0.3")
    notch = np.asarray(state.notch)
    if notch[0] >= 0:
        c = pos[notch, 0, :].mean(axis=0)
        ax.plot(c[0], c[1] - 1.2, "v", color="tab:red", ms=6, label="notch")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel(r"x / $\Delta$")
    ax.set_ylabel(r"y / $\Delta$")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    if title:
        ax.set_title(title)
    return ax


def snapshots_figure(model, states, labels):
    """Network snapshots side by side (e.g. before, during and after fracture)."""
    plt = _agg()
    t = model.topology
    fig, axes = plt.subplots(len(states), 1, figsize=(7, 3.2 * len(states) * t.rows / t.cols
                                                      + 1.0))
    axes = np.atleast_1d(axes)
    for ax, st, lab in zip(axes, states, labels, strict=True):
        draw_sample(model, st, ax=ax, title=lab, show_broken=False)
    return fig


def movie(model: Model, states, titles, path, fps: float = 5.0) -> None:
    """An animation of one realisation's ``states`` (unbatched, of one sample), one frame
    each drawn by :func:`draw_sample` in one fixed view, written to ``path`` by
    matplotlib's animation writers: GIF (``.gif``, Pillow, which matplotlib installs) or
    MP4 (``.mp4``, needs ffmpeg)."""
    from matplotlib import animation
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    states, titles = list(states), list(titles)
    if len(states) != len(titles) or not states:
        raise ValueError(f"movie needs one title per state and at least one state, got "
                         f"{len(states)} states and {len(titles)} titles")
    suffix = str(path).rsplit(".", 1)[-1].lower()
    if suffix == "gif":
        writer = animation.PillowWriter(fps=fps)
    elif suffix == "mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise ValueError(f"movie {path}: MP4 needs ffmpeg, which is not installed; "
                             "write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ValueError(f"movie {path}: the suffix must be .gif or .mp4")
    xy = np.concatenate([np.asarray(s.positions).reshape(-1, 2) for s in states])
    lo, hi = xy.min(axis=0) - 1.5, xy.max(axis=0) + 1.5
    t = model.topology
    fig, ax = _Figures.subplots(figsize=(min(12, 1.0 + 0.45 * t.cols * 3 / 2 * 1.3),
                                         min(9, 1.5 + 0.45 * t.rows * 3.03 / 2)))
    FigureCanvasAgg(fig)
    with writer.saving(fig, str(path), dpi=100):
        for state, title in zip(states, titles, strict=True):
            ax.clear()
            draw_sample(model, state, ax=ax, title=title)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            writer.grab_frame()
