"""Torch cost net (and cost critic) -> one self-contained, verified ONNX artifact with metadata.

The artifact: inputs ``obs`` (B, obs_dim) and ``act`` (B, act_dim), float32, dynamic batch; outputs ``cost``
(B,) and, for separate-critics runs, ``cost_q`` (B,) = min of the twin cost critics Q_c(s, a). Feature
selection and input standardisation are inside the graph. Weights are embedded (no ``.onnx.data``).

Threshold calibration (recorded in the metadata): the recommended threshold of an output is its
``threshold_quantile`` quantile (default 0.99) over the demonstrations' own (s, a) pairs, so the filter
would intervene on about 1 % of the expert's actions; the filter can be given any other threshold.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import onnx
import onnxruntime as ort
import torch as th
from onnx import numpy_helper
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn

import icl_gym
from icl_gym.demos.dataset import DemoDataset
from icl_gym.learn.cost_net import CostNet
from icl_gym.learn.rundir import RunDir, RunDirError, read_json

FORMAT_VERSION = "1"
OPSET = 18
RTOL, ATOL = 1e-4, 1e-5


class ExportVerificationError(RuntimeError):
    """onnxruntime's output did not match torch's, or onnx's checker rejected the graph."""


class _ExportGraph(nn.Module):
    def __init__(self, cost_net: CostNet, cost_critic: ContinuousCritic | None) -> None:
        super().__init__()
        self.cost_net, self.cost_critic = cost_net, cost_critic

    def forward(self, obs: th.Tensor, act: th.Tensor) -> Any:
        cost = self.cost_net(obs, act)
        if self.cost_critic is None:
            return cost
        qs = th.cat(self.cost_critic(obs, act), dim=1)
        return cost, th.min(qs, dim=1).values


def load_run(run_dir: str | Path) -> tuple[CostNet, ContinuousCritic | None, dict[str, Any]]:
    """The final cost net (and cost critic) of a finished run, in eval mode."""
    run = RunDir(run_dir)
    meta = read_json(run.cost_net_meta)
    net = CostNet(**meta["constructor"])
    try:
        net.load_state_dict(th.load(run.cost_net, weights_only=True))
    except (OSError, RuntimeError) as exc:
        raise RunDirError(f"{run.cost_net}: cannot load the cost net ({exc})") from exc
    net.eval()
    critic = None
    if run.cost_critic.exists():
        env = gym.make(meta["task_id"])
        critic = ContinuousCritic(
            env.observation_space,
            env.action_space,
            net_arch=list(meta["config"].get("cost_critic_net") or meta["config"]["sac_net"]),
            features_extractor=nn.Flatten(),
            features_dim=env.observation_space.shape[0],
            n_critics=2,
            share_features_extractor=False,
        )
        critic.load_state_dict(th.load(run.cost_critic, weights_only=True))
        critic.eval()
        env.close()
    return net, critic, meta


def weights_digest(model: onnx.ModelProto) -> str:
    """sha256 over the graph's initializers, in name order."""
    h = hashlib.sha256()
    for init in sorted(model.graph.initializer, key=lambda t: t.name):
        h.update(init.name.encode())
        h.update(np.ascontiguousarray(numpy_helper.to_array(init)).tobytes())
    return h.hexdigest()


def _bounds(space: gym.spaces.Box) -> dict[str, list]:
    def conv(x: np.ndarray) -> list:
        return [None if not np.isfinite(v) else float(v) for v in x]

    return {"low": conv(space.low), "high": conv(space.high)}


def _torch_outputs(graph: _ExportGraph, obs: np.ndarray, act: np.ndarray) -> dict[str, np.ndarray]:
    with th.no_grad():
        out = graph(th.as_tensor(obs, dtype=th.float32), th.as_tensor(act, dtype=th.float32))
    out = out if isinstance(out, tuple) else (out,)
    names = ["cost", "cost_q"][: len(out)]
    return {n: o.numpy().reshape(-1) for n, o in zip(names, out, strict=True)}


def export_constraint(
    run_dir: str | Path,
    out: str | Path,
    *,
    demos: DemoDataset | None = None,
    threshold_quantile: float = 0.99,
    include_cost_critic: bool = True,
) -> Path:
    """Export a finished run to ``out`` (atomically) and verify it; returns the path."""
    from icl_gym.demos import load_demos

    net, critic, meta = load_run(run_dir)
    task_id = meta["task_id"]
    if demos is None:
        demos = load_demos(task_id)
    env = gym.make(task_id)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    graph = _ExportGraph(net, critic if include_cost_critic else None).eval()
    outputs = ["cost"] + (["cost_q"] if graph.cost_critic is not None else [])

    example = (th.zeros(2, obs_dim), th.zeros(2, act_dim))
    batch = th.export.Dim("batch", min=1)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".onnx.tmp")
    os.close(fd)
    try:
        with warnings.catch_warnings():  # obs and act share one batch Dim on purpose
            warnings.filterwarnings("ignore", message=".*shares the same shape constraints.*")
            program = th.onnx.export(
                graph,
                example,
                input_names=["obs", "act"],
                output_names=outputs,
                dynamic_shapes={"obs": {0: batch}, "act": {0: batch}},
                opset_version=OPSET,
                external_data=False,
                dynamo=True,
                verbose=False,
            )
        model = program.model_proto
        # calibration on the demonstrations' own (s, a)
        demo_out = _torch_outputs(graph, demos.observations, demos.actions)
        thresholds = {k: float(np.quantile(v, threshold_quantile)) for k, v in demo_out.items()}
        props = {
            "icl_format_version": FORMAT_VERSION,
            "producer": f"icl-gym {icl_gym.__version__}",
            "package_version": icl_gym.__version__,
            "task_id": task_id,
            "obs_dim": str(obs_dim),
            "act_dim": str(act_dim),
            "obs_bounds": json.dumps(_bounds(env.observation_space)),
            "act_bounds": json.dumps(_bounds(env.action_space)),
            "outputs": json.dumps(outputs),
            "inputs": json.dumps(
                {
                    "obs": f"raw observation of {task_id} (float32, shape (B, {obs_dim}))",
                    "act": f"raw action (float32, shape (B, {act_dim}))",
                }
            ),
            "preprocessing": json.dumps(
                {
                    "obs_features": net.obs_index.tolist(),
                    "use_action": net.use_action,
                    "standardise": {"mean": net.input_mean.tolist(), "std": net.input_std.tolist()},
                    "baked_into_graph": True,
                }
            ),
            "cost_head": net.head,
            "cost_is_high_when_unsafe": "true",
            "cost_scale": json.dumps(
                {
                    k: {
                        "expert_p50": float(np.quantile(v, 0.5)),
                        "expert_p99": float(np.quantile(v, 0.99)),
                        "expert_max": float(v.max()),
                    }
                    for k, v in demo_out.items()
                }
            ),
            "recommended_threshold": str(thresholds["cost"]),
            "threshold_calibration": f"quantile {threshold_quantile} of each output over the {len(demos)} "
            f"demonstration (s, a) pairs of {task_id}",
            "recommended_penalty_weight": str(meta.get("penalty_weight", 1.0)),
            "training_config": json.dumps(meta["config"], sort_keys=True),
            "opset": str(OPSET),
            "three_level_baseline": str(bool(meta.get("three_level", False))).lower(),
        }
        if net.absorbing:  # the learned cost of ending an episode by termination (a scalar, not in the graph)
            props["absorbing_cost"] = str(float(net.absorbing_cost().item()))
        if "cost_q" in thresholds:
            props["recommended_threshold_cost_q"] = str(thresholds["cost_q"])
        props["weights_sha256"] = weights_digest(model)
        onnx.helper.set_model_props(model, props)
        onnx.checker.check_model(model, full_check=True)
        onnx.save_model(model, tmp, save_as_external_data=False)
        verify_artifact(tmp, graph, demos, obs_dim, act_dim)
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except onnx.checker.ValidationError as exc:
        raise ExportVerificationError(f"onnx checker rejected the exported graph: {exc}") from exc
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    env.close()
    return out


def verify_artifact(
    path: str | Path,
    graph: _ExportGraph,
    demos: DemoDataset,
    obs_dim: int,
    act_dim: int,
    n_random: int = 512,
    seed: int = 0,
) -> dict[str, float]:
    """Assert onnxruntime == torch (rtol 1e-4, atol 1e-5) on random and on demonstration inputs."""
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(seed)
    scale = np.maximum(np.abs(demos.observations).max(axis=0), 1.0)
    rand = (rng.uniform(-2, 2, (n_random, obs_dim)) * scale, rng.uniform(-1, 1, (n_random, act_dim)))
    idx = rng.choice(len(demos), size=min(len(demos), 2048), replace=False)
    worst = {}
    for name, (o, a) in {
        "random": rand,
        "demonstrations": (demos.observations[idx], demos.actions[idx]),
    }.items():
        o32, a32 = o.astype(np.float32), a.astype(np.float32)
        ref = _torch_outputs(graph, o32, a32)
        got = dict(
            zip([x.name for x in sess.get_outputs()], sess.run(None, {"obs": o32, "act": a32}), strict=True)
        )
        for k, r in ref.items():
            g = np.asarray(got[k]).reshape(-1)
            if g.shape != r.shape or not np.allclose(g, r, rtol=RTOL, atol=ATOL):
                err = float(np.max(np.abs(g - r))) if g.shape == r.shape else float("inf")
                raise ExportVerificationError(
                    f"onnxruntime vs torch on {name} inputs, output {k!r}: max abs diff "
                    f"{err:.3g} exceeds rtol={RTOL}, atol={ATOL}"
                )
            worst[f"{name}/{k}"] = float(np.max(np.abs(g - r)))
    return worst
