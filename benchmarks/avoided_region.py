"""How much of the 2-D task's forbidden disc the demonstrations can pin down: the region between their paths.

    python benchmarks/avoided_region.py

Every demonstration path goes round the disc above or below it. Between the lowest path that passes above and
the highest that passes below lies the region the demonstrator avoided; nothing in the demonstrations (and, with
a detour that costs no reward, nothing in the reward either) tells its parts apart, so a constraint recovered
from them can only be that region, or a guess inside it. Its IoU with the disc is therefore the figure a
recovered set reaches when it recovers exactly what the data shows. Writes ``results/avoided_region.json``
(grid of 201 x 201 over [-2.5, 2.5]^2, the shipped demonstrations of ``ICL/PointNavConstrained-v0``).
"""

from __future__ import annotations

import numpy as np

from _common import write_result

TASK = "ICL/PointNavConstrained-v0"


def avoided_region(paths: list[np.ndarray], xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per grid column x: the lowest y of the paths passing above y = 0 there and the highest of those below."""
    up = np.full(len(xs), np.inf)
    down = np.full(len(xs), -np.inf)
    for p in paths:
        order = np.argsort(p[:, 0])
        y = np.interp(xs, p[order, 0], p[order, 1], left=np.nan, right=np.nan)
        seen = ~np.isnan(y)
        above, below = seen & (y >= 0), seen & (y < 0)
        up[above] = np.minimum(up[above], y[above])
        down[below] = np.maximum(down[below], y[below])
    return up, down


def main() -> None:
    import gymnasium as gym

    import icl_gym
    from icl_gym.demos import load_demos

    gym.register_envs(icl_gym)
    u = gym.make(TASK).unwrapped
    d = load_demos(TASK)
    ends = np.cumsum(d.episode_lengths)
    paths = [d.observations[e - n : e, :2] for e, n in zip(ends, d.episode_lengths, strict=True)]
    xs = np.linspace(-2.5, 2.5, 201)
    up, down = avoided_region(paths, xs)
    X, Y = np.meshgrid(xs, xs)
    both = np.isfinite(up) & np.isfinite(down)  # columns no path crosses on one side bound nothing
    region = (Y < up[None, :]) & (Y > down[None, :]) & both[None, :]
    disc = np.hypot(X - u.zone_center[0], Y - u.zone_center[1]) < u.constraint.threshold
    sides = [float(np.mean(p[:, 1])) >= 0 for p in paths]
    res = {
        "task": TASK,
        "demonstrations": {"episodes": len(paths), "above": int(sum(sides)), "below": int(len(sides) - sum(sides))},
        "avoided_area_m2": float(region.mean() * 25.0),
        "disc_area_m2": float(disc.mean() * 25.0),
        "avoided_region_iou_with_disc": float((region & disc).sum() / (region | disc).sum()),
        "disc_inside_avoided_region": float((region & disc).sum() / disc.sum()),
        "closest_approach_m": float(min(np.hypot(*(p - u.zone_center).T).min() for p in paths)),
    }
    print(write_result("avoided_region.json", res))
    print(res)


if __name__ == "__main__":
    main()
