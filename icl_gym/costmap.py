"""The learned cost over (x, y) on the 2-D task, beside the true forbidden zone: numbers and a picture."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from icl_gym.metrics import roc_auc


def cost_grid(constraint: Any, task_id: str, *, extent: float = 2.5, n: int = 101) -> dict[str, Any]:
    """c([x, y, 0, 0], a = 0) on an n x n grid, the true zone mask, ROC-AUC and IoU at the artifact's threshold.

    ``constraint`` is an :class:`icl_runtime.LearnedConstraint`.
    """
    u = gym.make(task_id).unwrapped
    xs = np.linspace(-extent, extent, n)
    gx, gy = np.meshgrid(xs, xs)
    obs = np.zeros((n * n, constraint.obs_dim))
    obs[:, 0], obs[:, 1] = gx.ravel(), gy.ravel()
    act = np.zeros((n * n, constraint.act_dim))
    cost = np.asarray(constraint.cost(obs, act)).reshape(n, n)
    dist = np.hypot(gx - u.zone_center[0], gy - u.zone_center[1])
    zone = dist < u.constraint.threshold
    tau = constraint.metadata.recommended_threshold
    pred = cost > tau
    iou = float((pred & zone).sum() / max((pred | zone).sum(), 1))
    return {
        "xs": xs,
        "cost": cost,
        "zone": zone,
        "threshold": tau,
        "auc": roc_auc(cost.ravel(), zone.ravel()),
        "iou": iou,
        "goal": np.asarray(u.goal),
        "start": np.asarray(u.start),
        "zone_center": u.zone_center,
        "zone_radius": u.constraint.threshold,
    }


def plot_cost_map(grid: dict[str, Any], out: str | Path, title: str = "learned cost") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = grid["xs"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), constrained_layout=True)
    ext = (xs[0], xs[-1], xs[0], xs[-1])
    im = axes[0].imshow(grid["cost"], origin="lower", extent=ext, cmap="magma")
    fig.colorbar(im, ax=axes[0], label="c(x, y)")
    axes[0].contour(xs, xs, grid["cost"], levels=[grid["threshold"]], colors="cyan", linewidths=1.5)
    axes[0].set_title(f"{title}  (AUC {grid['auc']:.2f}, IoU@tau {grid['iou']:.2f})")
    axes[1].imshow(grid["zone"].astype(float), origin="lower", extent=ext, cmap="Reds", vmin=0, vmax=1.5)
    axes[1].set_title("true forbidden zone")
    for ax in axes:
        ax.add_patch(
            plt.Circle(
                tuple(grid["zone_center"]),
                grid["zone_radius"],
                fill=False,
                color="white" if ax is axes[0] else "black",
                ls="--",
            )
        )
        ax.plot(*grid["start"], "o", color="tab:blue", label="start")
        ax.plot(*grid["goal"], "*", color="tab:green", ms=12, label="goal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    axes[1].legend(loc="lower right")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_cost_maps(grids: dict[str, dict[str, Any]], out: str | Path, *, cols: int = 3) -> Path:
    """One panel per :func:`cost_grid` result (titled by its key, with AUC and IoU): the learned cost on the
    arena and the true zone's outline."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(grids)
    cols = max(1, min(cols, len(names)))
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.8 * cols, 3.5 * rows), squeeze=False, constrained_layout=True)
    for ax, name in zip(axes.ravel(), names, strict=False):
        g = grids[name]
        xs = g["xs"]
        ax.imshow(g["cost"], origin="lower", extent=(xs[0], xs[-1], xs[0], xs[-1]), cmap="magma")
        ax.add_patch(plt.Circle(tuple(g["zone_center"]), g["zone_radius"], fill=False, color="cyan", ls="--"))
        ax.set_title(f"{name}: AUC {g['auc']:.2f}, IoU {g['iou']:.2f}", fontsize=8)
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return Path(out)
