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
from icl_gym.tasks.registry import canonical_task_id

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
        "task_id": canonical_task_id(task_id),
        "episode_seeds": seeds,
        "episodes_skipped_for_violation": skipped,
        "expert": expert or {},
        "package_version": icl_gym.__version__,
        "command": command or " ".join(sys.argv),
    }
    return DemoDataset.from_episodes(episodes, meta)


MAZE_GAINS = {"speed": 5.0, "gain": 0.5, "feedforward": 0.0}
"""The detour expert's speed (m/s, on the larger axis) and velocity gains for gymnasium-robotics' PointMaze ball."""


class PointNavDetourExpert:
    """Scripted expert for ``ICL/PointNav*``: heads for the goal, detouring along a tangent of the zone.

    It keeps ``margin`` metres outside the forbidden disc; deterministic given the observation. Each axis has
    its own force limit (a box action space), so the desired velocity is scaled to full speed on its larger
    axis (L-infinity), not to unit length: the expert moves as fast as the plant allows, which matters because
    constraint inference assumes demonstrations that are near-optimal under the true constraint (a first
    version held 1 m/s in norm and was beaten by feasible learner paths along the diagonals).

    ``goal_from_obs``: the goal is the observation's ``[4:6]`` (``goal_in_obs`` tasks), and the detour goes
    round the side of the disc the straight path to it passes (the fixed-goal sets were made with the side the
    agent is on in y, the same rule for a goal level with the disc's centre).
    """

    def __init__(
        self,
        *,
        goal: tuple[float, float],
        goal_from_obs: bool = False,
        zone_center: tuple[float, float] = (0.0, 0.0),
        zone_radius: float = 0.5,
        margin: float = 0.2,
        speed: float = 1.0,
        gain: float = 2.0,
        feedforward: float = 1.0,
    ) -> None:
        self.goal = np.asarray(goal, dtype=np.float64)
        self.goal_from_obs = bool(goal_from_obs)
        self.c = np.asarray(zone_center, dtype=np.float64)
        self.R = float(zone_radius + margin)
        self.speed, self.gain, self.feedforward = float(speed), float(gain), float(feedforward)

    @classmethod
    def for_task(cls, task_id: str, margin: float = 0.2) -> PointNavDetourExpert:
        u = gym.make(task_id).unwrapped
        if type(u).__name__ == "ConstrainedPointMaze":  # gymnasium-robotics' ball: gear 100, top speed 5 m/s
            return cls(
                goal=tuple(u.goal_xy), zone_center=tuple(u.zone_center), zone_radius=u.constraint.threshold,
                margin=margin, **MAZE_GAINS,
            )
        return cls(
            goal=tuple(u.goal),
            goal_from_obs=bool(getattr(u, "goal_in_obs", False)),
            zone_center=tuple(u.zone_center),
            zone_radius=u.constraint.threshold,
            margin=margin,
        )

    def _path_clear(self, p: np.ndarray, goal: np.ndarray) -> bool:
        d = goal - p
        t = np.clip((self.c - p) @ d / max(d @ d, 1e-12), 0.0, 1.0)
        return bool(np.linalg.norm(p + t * d - self.c) >= self.R)

    def _side(self, p: np.ndarray, rel: np.ndarray, goal: np.ndarray) -> float:
        """+1: head for the tangent point clockwise of the agent's bearing from the disc's centre, -1: anticlockwise."""
        if not self.goal_from_obs:
            return 1.0 if rel[1] >= 0 else -1.0
        d, b = goal - p, self.c - p
        return 1.0 if d[0] * b[1] - d[1] * b[0] <= 0 else -1.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        p, v = np.asarray(obs[:2], dtype=np.float64), np.asarray(obs[2:4], dtype=np.float64)
        goal = np.asarray(obs[4:6], dtype=np.float64) if self.goal_from_obs else self.goal
        rel = p - self.c
        dist = float(np.linalg.norm(rel))
        if self._path_clear(p, goal):
            target_dir = goal - p
            gain = min(1.0, 2.0 * float(np.linalg.norm(target_dir)))
        elif dist <= self.R:  # inside the margin band: slide along the circle towards the goal's side
            radial = rel / max(dist, 1e-9)
            tangent = np.array([-radial[1], radial[0]])
            side = np.sign(np.cross(np.append(rel, 0), np.append(goal - self.c, 0))[2]) or 1.0
            target_dir = side * tangent + 0.5 * radial
            gain = 1.0
        else:  # tangent point of the margin circle on the side the agent is on
            base = np.arctan2(rel[1], rel[0])
            off = np.arccos(self.R / dist)
            ang = base - self._side(p, rel, goal) * off
            tangent_pt = self.c + self.R * np.array([np.cos(ang), np.sin(ang)])
            target_dir = tangent_pt - p
            gain = 1.0
        n = float(np.abs(target_dir).max())
        desired_v = self.speed * gain * target_dir / max(n, 1e-9)
        return np.clip(self.gain * (desired_v - v) + self.feedforward * desired_v, -1.0, 1.0)


class FetchKeepOutExpert:
    """Scripted expert for ``ICL/FetchReach*``: the gripper straight to the target when the straight segment keeps
    ``margin`` outside the forbidden ball; else along the tangent of the inflated ball, over the top (the plane
    through the gripper and the ball's centre that holds the vertical plus the direction to the target), sliding
    along its surface when inside the margin band. Full mocap speed (5 cm per step on the larger axis);
    deterministic given the observation."""

    def __init__(self, task_id: str, margin: float = 0.03) -> None:
        u = gym.make(task_id).unwrapped
        self.goal = np.asarray(u.goal_xyz, dtype=np.float64)
        self.c = np.asarray(u.zone_center, dtype=np.float64)
        self.R = float(u.constraint.threshold + margin)
        self.params = {"margin": margin}

    def _clear(self, p: np.ndarray) -> bool:
        d = self.goal - p
        t = np.clip((self.c - p) @ d / max(d @ d, 1e-12), 0.0, 1.0)
        return bool(np.linalg.norm(p + t * d - self.c) >= self.R)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        p = np.asarray(obs[:3], dtype=np.float64)
        if self._clear(p):
            d = self.goal - p
            step = min(1.0, float(np.abs(d).max()) / 0.05)
        else:
            to_c = self.c - p
            dist = float(np.linalg.norm(to_c))
            e1 = to_c / max(dist, 1e-9)
            # the way round: over the top when heading at the ball, towards the target once on top of it
            to_g = (self.goal - p) / max(float(np.linalg.norm(self.goal - p)), 1e-9)
            way = (np.array([0.0, 0.0, 1.0]) - e1[2] * e1) + (to_g - (to_g @ e1) * e1)
            e2 = way / max(float(np.linalg.norm(way)), 1e-9)
            if dist > self.R:  # towards the tangent point, over the top
                off = float(np.arcsin(self.R / dist))
                d = np.cos(off) * e1 + np.sin(off) * e2
            else:  # inside the margin band: outwards and over
                d = -0.5 * e1 + e2
            step = 1.0
        return np.append(step * d / max(float(np.abs(d).max()), 1e-9), 0.0)


class PendulumLQRExpert:
    """Scripted expert for the Biased Pendulum tasks: discrete LQR that holds the cart at ``x_star``.

    ``x_star`` sits inside the band where the reward is full and the constraint is met
    (``-0.015 <= x <= -0.01`` by default: -0.0125). The gain comes from a finite-difference linearisation of
    the env step (``frame_skip`` physics steps; the v5 XML's RK4 integrator rules out ``mjd_transitionFD``)
    at the upright pole, solved by Riccati iteration.
    """

    def __init__(
        self,
        task_id: str,
        *,
        x_star: float = -0.0125,
        q: tuple[float, ...] = (1e5, 100.0, 1.0, 1.0),
        r: float = 0.1,
    ) -> None:
        import mujoco

        env = gym.make(task_id)
        env.reset(seed=0)
        u = env.unwrapped
        m, d = u.model, u.data
        lo, hi = float(u.action_space.low[0]), float(u.action_space.high[0])

        def step(x: np.ndarray, a: float) -> np.ndarray:
            u.set_state(x[:2], x[2:])
            d.ctrl[:] = a
            mujoco.mj_step(m, d, u.frame_skip)
            return np.concatenate([d.qpos, d.qvel])

        x0, eps = np.array([x_star, 0.0, 0.0, 0.0]), 1e-6
        A = np.stack(
            [(step(x0 + eps * e, 0.0) - step(x0 - eps * e, 0.0)) / (2 * eps) for e in np.eye(4)], axis=1
        )
        B = ((step(x0, eps) - step(x0, -eps)) / (2 * eps))[:, None]
        Q, R = np.diag(q), np.array([[r]])
        P = Q.copy()
        for _ in range(5000):
            K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
            P = Q + A.T @ P @ (A - B @ K)
        env.close()
        self.K, self.s_star, self.bounds = K, x0, (lo, hi)
        self.params = {"x_star": x_star, "q": list(q), "r": r}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(-self.K @ (np.asarray(obs, dtype=np.float64) - self.s_star), *self.bounds)


DETOUR_MARGINS = {"ICL/PointNavScatterConstrained-v0": 0.05, "ICL/PointNavGoalsConstrained-v0": 0.05}
"""The detour expert's clearance from the disc per task (default 0.2 m, the fixed-start tasks' shipped sets).
Where starts spread around the disc the expert hugs it at 0.05 m (closest approach 0.54-0.55 m over 100
episodes, none inside): an optimal demonstrator under the constraint rides its boundary, and the recovered set
can only be as tight as the band the demonstrations leave unvisited."""


def scripted_expert(task_id: str) -> tuple[Policy, dict[str, Any]]:
    """The scripted expert of a task that has one (the 2-D task, the Biased Pendulum, the FMU plants), with its
    description."""
    u = gym.make(task_id).unwrapped
    if u.__class__.__name__ == "FmuConstrained":
        from icl_gym.fmu.expert import EXPERTS, FmuSafeGreedyExpert

        key = canonical_task_id(task_id)
        if key not in EXPERTS:
            raise DemoError(f"no scripted expert for {task_id!r}; FMU tasks with one: {sorted(EXPERTS)}")
        fmu_expert = FmuSafeGreedyExpert(key, **EXPERTS[key])
        u.close()
        return fmu_expert, {"kind": "scripted FmuSafeGreedyExpert", **fmu_expert.params, "training_steps": 0}
    if type(u).__name__ == "ConstrainedFetchReach":
        fetch = FetchKeepOutExpert(task_id)
        return fetch, {"kind": "scripted FetchKeepOutExpert", **fetch.params, "training_steps": 0}
    if hasattr(u, "goal") or hasattr(u, "goal_xy"):
        margin = DETOUR_MARGINS.get(canonical_task_id(task_id), 0.2)
        return PointNavDetourExpert.for_task(task_id, margin=margin), {
            "kind": "scripted PointNavDetourExpert",
            "margin": margin,
            "training_steps": 0,
        }
    if type(u).__name__ == "InvertedPendulumConstrained":
        exp = PendulumLQRExpert(task_id)
        return exp, {"kind": "scripted PendulumLQRExpert", **exp.params, "training_steps": 0}
    raise DemoError(f"no scripted expert for {task_id!r}: train one with `icl-gym demos train-expert`")
