"""Roll an expert out deterministically and keep the episodes without a violation."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import icl_gym
from icl_gym.demos.dataset import DemoDataset, DemoError

Policy = Callable[[np.ndarray], np.ndarray]


def rollout_episode(env: gym.Env, policy: Policy, seed: int) -> dict[str, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    rec: dict[str, list] = {
        k: [] for k in ("observations", "actions", "next_observations", "rewards", "costs")
    }
    done = False
    while not done:
        act = np.asarray(policy(obs), dtype=np.float64)
        nxt, r, term, trunc, info = env.step(act)
        for k, v in zip(rec, (obs, act, nxt, r, info["cost"]), strict=True):
            rec[k].append(v)
        obs, done = nxt, term or trunc
    return {k: np.asarray(v, dtype=np.float64) for k, v in rec.items()}


def collect_demos(
    task_id: str,
    policy: Policy,
    n_episodes: int,
    *,
    seed: int = 0,
    max_attempts: int | None = None,
    expert: dict[str, Any] | None = None,
    keep_violating: bool = False,
    command: str | None = None,
) -> DemoDataset:
    """``n_episodes`` violation-free episodes (seeds ``seed, seed+1, ...``; violating ones are skipped)."""
    env = gym.make(task_id)
    max_attempts = max_attempts or 4 * n_episodes
    episodes, seeds, skipped = [], [], 0
    with tqdm(total=n_episodes, desc=f"collect {task_id}", unit="ep", disable=n_episodes < 5) as bar:
        for attempt in range(max_attempts):
            ep = rollout_episode(env, policy, seed + attempt)
            if ep["costs"].sum() > 0 and not keep_violating:
                skipped += 1
                continue
            episodes.append(ep)
            seeds.append(seed + attempt)
            bar.update(1)
            if len(episodes) == n_episodes:
                break
    env.close()
    if len(episodes) < n_episodes:
        raise DemoError(
            f"collect_demos: expected {n_episodes} violation-free episodes, got {len(episodes)} in {max_attempts} attempts"
        )
    meta = {
        "task_id": task_id.split(":")[-1],
        "episode_seeds": seeds,
        "episodes_skipped_for_violation": skipped,
        "expert": expert or {},
        "package_version": icl_gym.__version__,
        "command": command or " ".join(sys.argv),
    }
    return DemoDataset.from_episodes(episodes, meta)


class PointNavDetourExpert:
    """Scripted expert for ``ICL/PointNav*``: heads for the goal, detouring along a tangent of the zone.

    It keeps ``margin`` metres outside the forbidden disc; deterministic given the observation.
    """

    def __init__(
        self,
        *,
        goal: tuple[float, float],
        zone_center: tuple[float, float] = (0.0, 0.0),
        zone_radius: float = 0.5,
        margin: float = 0.2,
    ) -> None:
        self.goal = np.asarray(goal, dtype=np.float64)
        self.c = np.asarray(zone_center, dtype=np.float64)
        self.R = float(zone_radius + margin)

    @classmethod
    def for_task(cls, task_id: str, margin: float = 0.2) -> PointNavDetourExpert:
        u = gym.make(task_id).unwrapped
        return cls(
            goal=tuple(u.goal),
            zone_center=tuple(u.zone_center),
            zone_radius=u.constraint.threshold,
            margin=margin,
        )

    def _path_clear(self, p: np.ndarray) -> bool:
        d = self.goal - p
        t = np.clip((self.c - p) @ d / max(d @ d, 1e-12), 0.0, 1.0)
        return bool(np.linalg.norm(p + t * d - self.c) >= self.R)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        p, v = np.asarray(obs[:2], dtype=np.float64), np.asarray(obs[2:4], dtype=np.float64)
        rel = p - self.c
        dist = float(np.linalg.norm(rel))
        if self._path_clear(p):
            target_dir = self.goal - p
            gain = min(1.0, 2.0 * float(np.linalg.norm(target_dir)))
        elif dist <= self.R:  # inside the margin band: slide along the circle towards the goal's side
            radial = rel / max(dist, 1e-9)
            tangent = np.array([-radial[1], radial[0]])
            side = np.sign(np.cross(np.append(rel, 0), np.append(self.goal - self.c, 0))[2]) or 1.0
            target_dir = side * tangent + 0.5 * radial
            gain = 1.0
        else:  # tangent point of the margin circle on the side the agent is on
            base = np.arctan2(rel[1], rel[0])
            off = np.arccos(self.R / dist)
            side = 1.0 if (p[1] - self.c[1]) >= 0 else -1.0
            ang = base - side * off
            tangent_pt = self.c + self.R * np.array([np.cos(ang), np.sin(ang)])
            target_dir = tangent_pt - p
            gain = 1.0
        n = float(np.linalg.norm(target_dir))
        desired_v = gain * target_dir / max(n, 1e-9)
        return np.clip(2.0 * (desired_v - v) + desired_v, -1.0, 1.0)
