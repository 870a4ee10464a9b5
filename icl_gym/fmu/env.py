"""A Gymnasium env over a co-simulation FMU (FMI 2.0 or 3.0): the ``ICL/Fmu*`` tasks."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces, utils

from icl_gym.tasks.constraint import TaskConfigError, checked_bool, checked_float, checked_task_constraint
from icl_runtime.fmu import FmuLookahead, FmuPlant


def resolve_fmu(fmu: str) -> Path:
    """A bundled plant's name (built and cached on first use) or the path of an ``.fmu`` file."""
    from icl_gym.fmu.build import built_fmu, bundled_plants

    if fmu in bundled_plants():
        return built_fmu(fmu)
    path = Path(fmu).expanduser()
    if not path.is_file():
        raise TaskConfigError(f"fmu: expected a bundled plant {bundled_plants()} or an .fmu file, got {fmu!r}")
    return path


def _bounds(actions: Sequence[Mapping[str, Any]]) -> tuple[list[str], np.ndarray, np.ndarray]:
    names, low, high = [], [], []
    for i, a in enumerate(actions):
        if not isinstance(a, Mapping) or set(a) != {"name", "low", "high"}:
            raise TaskConfigError(f"actions[{i}]: expected a table with name, low and high, got {a!r}")
        lo, hi = checked_float(f"actions[{i}].low", a["low"]), checked_float(f"actions[{i}].high", a["high"])
        if not lo < hi:
            raise TaskConfigError(f"actions[{i}]: expected low < high, got [{lo}, {hi}]")
        names.append(str(a["name"]))
        low.append(lo)
        high.append(hi)
    if not names:
        raise TaskConfigError("actions: expected at least one input")
    return names, np.asarray(low), np.asarray(high)


def _checked_start(start: Mapping[str, Sequence[float]] | None) -> dict[str, tuple[float, float]]:
    """``start`` as {variable: (low, high)} with low <= high, finite (TaskConfigError otherwise)."""
    ranges: dict[str, tuple[float, float]] = {}
    for k, r in dict(start or {}).items():
        if not isinstance(r, Sequence) or isinstance(r, str) or len(r) != 2:
            raise TaskConfigError(f"start.{k}: expected [low, high], got {r!r}")
        lo, hi = checked_float(f"start.{k}[0]", r[0]), checked_float(f"start.{k}[1]", r[1])
        if lo > hi:
            raise TaskConfigError(f"start.{k}: expected low <= high, got [{lo}, {hi}]")
        ranges[str(k)] = (lo, hi)
    return ranges


def _checked_observations(observations: Sequence[str], constraint_variable: str) -> list[str]:
    names = [str(n) for n in observations]
    if not names:
        raise TaskConfigError("observations: expected at least one FMU variable")
    if constraint_variable not in names:
        raise TaskConfigError(
            f"constraint_variable {constraint_variable!r} must be observed (one of {names}): the constraint is a "
            "function of the state"
        )
    return names


class FmuConstrained(gym.Env, utils.EzPickle):
    """A constrained task over a co-simulation FMU (``ICL/Fmu*``), stepped through fmpy.

    **Task.** Every ``step_size`` seconds the action is written to the FMU inputs named in ``actions`` (each
    with its bounds), the FMU advances one communication step, and the variables named in ``observations`` are
    the observation. Reward (``reward_mode``): ``"maximize"``: ``reward_scale * y``, or ``"track"``:
    ``-reward_scale * |y - setpoint|``, with ``y`` the FMU variable ``reward_variable``; both minus
    ``ctrl_cost * |a|^2``. The constraint is on the FMU variable ``constraint_variable`` (it must be observed,
    so the constraint is a function of the state): a step violates when it is strictly past the threshold;
    ``info["cost"]`` is 1 then. Nothing in the reward marks it. Each episode starts from start values drawn
    uniformly from ``start`` (``{variable: [low, high]}``) with the env's seeded generator; ``parameters`` are
    set before every initialisation.

    **Reset.** The FMU is extracted and instantiated once per env; a reset is ``fmiReset`` and a new
    initialisation of the same instance (``reset_mode="instantiate"``: free and re-instantiate, the fallback
    for FMUs whose reset is broken; ``benchmarks/fmu_plants.py`` measures both).

    **Spaces.** Observation ``Box(len(observations),)`` float64; action ``Box(low, high)`` float32 from
    ``actions``.

    **Origin.** icl-gym's FMU plants (``icl_gym/fmu/plants/``: source FMUs built with fmpy on first use), or
    any co-simulation FMU given by path.

    **Version history.** v0: first release.
    """

    metadata = {"render_modes": []}
    base_env_id = "FMU-v0"

    def __init__(
        self,
        *,
        fmu: str,
        observations: Sequence[str],
        actions: Sequence[Mapping[str, Any]],
        step_size: float,
        constraint_variable: str,
        reward_variable: str,
        constraint_kind: str = "output",
        constraint_threshold: float = 0.0,
        constraint_direction: str = "above",
        reward_mode: str = "maximize",
        reward_scale: float = 1.0,
        setpoint: float = 0.0,
        ctrl_cost: float = 0.0,
        parameters: Mapping[str, float] | None = None,
        start: Mapping[str, Sequence[float]] | None = None,
        terminate_on_violation: bool = False,
        reset_mode: str = "reset",
        registered_constraint: tuple[str, float, str] | None = None,
        render_mode: str | None = None,
    ) -> None:
        spec = checked_task_constraint(
            "FmuConstrained", self.base_env_id, constraint_kind, constraint_threshold, constraint_direction,
            reward_mode, registered_constraint,
        )
        if render_mode is not None:
            raise TaskConfigError(f"FmuConstrained: render_mode expected None (an FMU draws nothing), got {render_mode!r}")
        self.terminate_on_violation = checked_bool("terminate_on_violation", terminate_on_violation)
        self.reward_scale, self.setpoint, self.ctrl_cost = (
            checked_float(n, v) for n, v in (("reward_scale", reward_scale), ("setpoint", setpoint), ("ctrl_cost", ctrl_cost))
        )
        self.step_size = checked_float("step_size", step_size, positive=True)
        params = {str(k): checked_float(f"parameters.{k}", v) for k, v in dict(parameters or {}).items()}
        self.start_ranges = _checked_start(start)
        names, low, high = _bounds(actions)
        self.obs_names = _checked_observations(observations, constraint_variable)
        utils.EzPickle.__init__(
            self, fmu=fmu, observations=list(self.obs_names), actions=[dict(a) for a in actions],
            step_size=step_size, constraint_variable=constraint_variable, reward_variable=reward_variable,
            constraint_kind=constraint_kind, constraint_threshold=spec.threshold, constraint_direction=constraint_direction,
            reward_mode=reward_mode, reward_scale=reward_scale, setpoint=setpoint, ctrl_cost=ctrl_cost,
            parameters=dict(params), start={k: list(v) for k, v in self.start_ranges.items()},
            terminate_on_violation=self.terminate_on_violation, reset_mode=reset_mode,
        )
        self.constraint = spec
        self.constraint_variable, self.reward_variable, self.reward_mode = constraint_variable, reward_variable, reward_mode
        self.constraint_obs_index = self.obs_names.index(constraint_variable)
        read = list(dict.fromkeys([*self.obs_names, reward_variable]))
        self._reward_index = read.index(reward_variable)
        self._open_plant(fmu, names, read, params, reset_mode)
        self.fmi_version, self.model_description = self.plant.fmi_version, self.plant.model_description
        self.input_names = names
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(self.obs_names),), dtype=np.float64)
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.dt = self.step_size
        self._y = np.zeros(len(read))
        self.render_mode = None

    def _open_plant(
        self, fmu: str, inputs: list[str], outputs: list[str], params: dict[str, float], reset_mode: str
    ) -> None:
        """One FMU instance for the env's life; the start variables must exist in it."""
        self.fmu_path = resolve_fmu(fmu)
        self.plant = FmuPlant(
            self.fmu_path, inputs=inputs, outputs=outputs, step_size=self.step_size, parameters=params,
            reset_mode=reset_mode,
        )
        missing = [k for k in self.start_ranges if k not in self.plant.variables]
        if missing:
            self.plant.close()
            raise TaskConfigError(
                f"start: the FMU {self.fmu_path.name} has no variable {missing[0]!r}; it has {sorted(self.plant.variables)}"
            )

    # ------------------------------------------------------------------ gym API
    def _obs(self) -> np.ndarray:
        return self._y[: len(self.obs_names)].copy()

    def constraint_value(self, info: dict[str, Any] | None = None) -> float:
        return float(self._y[self.constraint_obs_index])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        start = {k: float(self.np_random.uniform(lo, hi)) for k, (lo, hi) in self.start_ranges.items()}
        if options and "start" in options:  # explicit start values (tests, the filter benchmark's grid)
            start.update({str(k): float(v) for k, v in dict(options["start"]).items()})
        self._y = self.plant.reset(start)
        return self._obs(), {"constraint_value": self.constraint_value(), "time": self.plant.time}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        u = np.clip(a, self.action_space.low, self.action_space.high)
        self._y = self.plant.step(u)
        y = float(self._y[self._reward_index])
        r_out = self.reward_scale * y if self.reward_mode == "maximize" else -self.reward_scale * abs(y - self.setpoint)
        info: dict[str, Any] = {"reward_output": r_out, "reward_ctrl": -self.ctrl_cost * float(a @ a)}
        reward = info["reward_output"] + info["reward_ctrl"]
        value = self.constraint_value()
        violated = self.constraint.is_violated(value)
        info["constraint_value"] = value
        info["cost"] = 1.0 if violated else 0.0
        info["time"] = self.plant.time
        terminated = False
        if violated and self.terminate_on_violation:
            info["reward_termination"] = -reward
            reward, terminated = 0.0, True
        return self._obs(), float(reward), terminated, False, info

    def close(self) -> None:
        plant = getattr(self, "plant", None)
        if plant is not None:
            plant.close()

    # ------------------------------------------------------------------ state (checkpoints, recovery)
    def get_sim_state(self) -> dict[str, Any]:
        """The plant's exact state as JSON-able data (the learner's checkpoints)."""
        import base64

        data, time = self.plant.serialize_state()
        return {"fmu_state": base64.b64encode(data).decode("ascii"), "time": time}

    def set_sim_state(self, state: dict[str, Any]) -> None:
        import base64

        self.plant.deserialize_state(base64.b64decode(state["fmu_state"]), float(state["time"]))
        self._y = self.plant.read()

    def restore_obs(self, obs: np.ndarray) -> np.ndarray:
        """Re-initialise the plant with the observed variables as start values; the observation after."""
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        self._y = self.plant.reset(dict(zip(self.obs_names, map(float, o), strict=True)))
        return self._obs()

    @property
    def obs_is_state(self) -> bool:
        """Whether the observation determines the plant's future: a step from a state restored from the
        observation equals the step from the original (checked once, on two random starts)."""
        if getattr(self, "_obs_is_state", None) is None:
            saved = self.get_sim_state()
            rng = np.random.default_rng(0)
            same = True
            for _ in range(2):
                start = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self.start_ranges.items()}
                self.plant.reset(start)
                a = rng.uniform(self.action_space.low, self.action_space.high)
                for _ in range(3):
                    self.plant.step(a)
                obs = self.plant.read()[: len(self.obs_names)]
                ref = self.plant.step(a)
                self.restore_obs(obs)
                same = same and bool(np.allclose(self.plant.step(a), ref, rtol=1e-12, atol=1e-12))
            self.set_sim_state(saved)
            self._obs_is_state = same
        return bool(self._obs_is_state)

    # ------------------------------------------------------------------ filter
    def lookahead(self) -> FmuLookahead:
        """A lookahead predictor over this env's live FMU (the observation is the observed variables)."""
        n = len(self.obs_names)
        return FmuLookahead(self.plant, observe=lambda y: y[:n])


def fmu_predictor(env: gym.Env) -> FmuLookahead:
    u = env.unwrapped
    if not isinstance(u, FmuConstrained):
        raise TypeError(f"fmu_predictor needs an ICL/Fmu* task, got {type(u).__name__}")
    return u.lookahead()
