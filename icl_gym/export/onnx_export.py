"""Torch cost net (and cost critic) -> one self-contained, verified, sealed ONNX artifact with metadata.

The artifact (keys in :mod:`icl_runtime.schema`): inputs ``obs`` (B, obs_dim) and ``act`` (B, act_dim),
float32, dynamic batch. Outputs:

* ``cost`` (B,): for runs with ``recovery = "counterfactual"`` the recovered constraint, P(infeasible) in (0, 1)
  (``constraint_kind = "recovered"``); otherwise the IRL cost (``"irl"``);
* ``irl_cost`` (B,): the IRL game's reward correction, when ``cost`` is the recovered constraint;
* ``cost_q`` (B,): min of the twin cost critics Q_c(s, a), for separate-critics runs.

Feature selection and input standardisation are inside the graph; weights are embedded (no ``.onnx.data``).

Thresholds (recorded with how they were chosen): the recovered constraint's comes from the run's own
calibration on demonstrations held out from its fit (``icl_gym.learn.recovery.calibrate``); every other
output's is its ``threshold_quantile`` quantile (default 0.99) over the demonstrations' (s, a) pairs. The
demonstrations are the ones the run was trained on (path and checksum recorded in the run; a different set is
refused).
"""

from __future__ import annotations

import base64
import csv
import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import onnx
import onnx.utils
import onnxruntime as ort
import torch as th
from onnx import numpy_helper
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn

import icl_gym
from icl_gym.atomic import write_atomic
from icl_gym.demos.dataset import DemoDataset
from icl_gym.learn.cost_net import BASE_CLIP, CostNet
from icl_gym.learn.rundir import RunDir, RunDirError, box_from_record, read_json
from icl_runtime import schema

FORMAT_VERSION = schema.FORMAT_VERSION
OPSET = 18
RTOL, ATOL = 1e-4, 1e-5


class ExportVerificationError(RuntimeError):
    """onnxruntime's output did not match torch's, or onnx's checker rejected the graph."""


class _ExportGraph(nn.Module):
    def __init__(
        self,
        cost_net: CostNet,
        cost_critic: ContinuousCritic | None,
        recovered: CostNet | None = None,
    ) -> None:
        super().__init__()
        self.cost_net, self.cost_critic, self.recovered = cost_net, cost_critic, recovered

    @property
    def output_names(self) -> list[str]:
        names = ["cost"] + (["irl_cost"] if self.recovered is not None else [])
        return names + (["cost_q"] if self.cost_critic is not None else [])

    def forward(self, obs: th.Tensor, act: th.Tensor) -> Any:
        outs = [self.cost_net(obs, act)]
        if self.recovered is not None:
            outs.insert(0, self.recovered(obs, act))
        if self.cost_critic is not None:
            qs = th.cat(self.cost_critic(obs, act), dim=1)
            outs.append(th.min(qs, dim=1).values)
        return outs[0] if len(outs) == 1 else tuple(outs)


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
        from icl_gym.learn.config import from_record
        from icl_gym.learn.sac import add_layer_norm

        recorded = from_record(meta["config"])
        obs_space, act_space = run_spaces(meta)
        critic = ContinuousCritic(
            obs_space,
            act_space,
            net_arch=list(recorded.sac.cost_critic_net or recorded.sac.net),
            features_extractor=nn.Flatten(),
            features_dim=obs_space.shape[0],
            n_critics=recorded.sac.cost_critics,
            share_features_extractor=False,
        )
        if recorded.sac.critic_layer_norm:
            add_layer_norm(critic)
        try:
            critic.load_state_dict(th.load(run.cost_critic, weights_only=True))
        except (OSError, RuntimeError) as exc:
            raise RunDirError(f"{run.cost_critic}: cannot load the cost critic ({exc})") from exc
        critic.eval()
    return net, critic, meta


def _check_constraint_trained(run_dir: str | Path) -> None:
    """Refuse a run whose cost network was never trained: every epoch of its ``progress.csv`` ran with the
    constraint inactive (a warm start that outlasted the run), so the exported cost would be the initial
    network's, the same everywhere, and its threshold would block nothing. A run without the file passes."""
    path = RunDir(run_dir).progress
    if not path.exists():
        return
    with open(path, newline="") as fh:
        active = [row.get("constraint_active") for row in csv.DictReader(fh)]
    if active and all(a == "0" for a in active):
        raise RunDirError(
            f"{run_dir}: the constraint was never trained (constraint_active is 0 in all {len(active)} epochs of "
            f"{path.name}: the warm start lasted the whole run); train it longer than its warm start "
            "(loop.total_steps), or export a run with a recovered set (recovery.mode)"
        )


def run_spaces(meta: dict[str, Any]) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The run's observation and action spaces, as it recorded them (a run finished before runs recorded
    them: from the task's env)."""
    if "spaces" in meta:
        return box_from_record(meta["spaces"]["observation"]), box_from_record(meta["spaces"]["action"])
    env = gym.make(meta["task_id"])
    spaces = env.observation_space, env.action_space
    env.close()
    return spaces  # type: ignore[return-value]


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
    return {n: o.numpy().reshape(-1) for n, o in zip(graph.output_names, out, strict=True)}


def _upgrade_feasibility_state(state: dict[str, Any]) -> dict[str, Any]:
    """Run folders written before the classifier became a :class:`CostNet` (commit 6f08622) hold one
    ``mlp`` Sequential (Linear, ReLU, ..., Linear): its last Linear is CostNet's ``out``, the rest its ``body``."""
    old = sorted({int(k.split(".")[1]) for k in state if k.startswith("mlp.")})
    if not old:
        return state
    rename = {i: ("out" if i == old[-1] else f"body.{i}") for i in old}
    return {
        (f"{rename[int(k.split('.')[1])]}.{k.split('.', 2)[2]}" if k.startswith("mlp.") else k): v
        for k, v in state.items()
    }


def load_recovered(run_dir: str | Path) -> tuple[CostNet, dict[str, Any]] | None:
    """The run's recovered constraint and its report, or None for a run without recovery."""
    run = RunDir(run_dir)
    if not run.feasibility_meta.exists():
        return None
    meta = read_json(run.feasibility_meta)
    try:
        # head "sigmoid" (folders from before 6f08622 do not record it); standardisation is in the state dict
        net = CostNet(**{"head": "sigmoid", **meta["constructor"]})
        net.load_state_dict(_upgrade_feasibility_state(th.load(run.feasibility_net, weights_only=True)))
    except (OSError, RuntimeError, KeyError, TypeError, EOFError) as exc:
        raise RunDirError(f"{run.feasibility_net}: cannot load the recovered constraint ({exc})") from exc
    net.eval()
    return net, meta["report"]


def run_demos(run_dir: str | Path, demos: DemoDataset | None) -> DemoDataset:
    """The demonstrations the run was trained on: loaded from its recorded path, or ``demos`` checked against
    the recorded checksum (a different set is refused: the threshold would be calibrated on other data)."""
    from icl_gym.demos import load_demos

    record = read_json(RunDir(run_dir).config)
    want = record["demos"].get("checksum")
    if demos is None:
        source = record["demos"].get("path") or record["task_id"]
        if not str(source).startswith("ICL/") and not Path(source).exists():
            raise RunDirError(
                f"{run_dir}: the run's demonstrations {source} are gone; pass the same set (checksum {want})"
            )
        # the checksum below ties it to the set the run was trained on (and checked against the task then)
        demos = load_demos(source, task_id=record["task_id"], check_spaces=False)
    got = demos.metadata.get("checksum")
    if want is not None and got != want:
        raise RunDirError(
            f"{run_dir}: demonstrations differ from the run's: checksum expected {want} (recorded at training), "
            f"got {got}"
        )
    return demos


def export_constraint(
    run_dir: str | Path,
    out: str | Path,
    *,
    demos: DemoDataset | None = None,
    threshold_quantile: float = 0.99,
    include_cost_critic: bool = True,
    sign_key: bytes | None = None,
) -> Path:
    """Export a finished run to ``out`` (atomically), verify it against torch, and seal it; returns the path.

    ``sign_key``: seal with HMAC-SHA256 under this secret (the runtime then needs the key to load it)."""
    if not 0.0 < threshold_quantile < 1.0:
        raise ValueError(f"threshold_quantile: expected a number in (0, 1), got {threshold_quantile}")
    net, critic, meta = load_run(run_dir)
    recovered = load_recovered(run_dir)
    if recovered is None:
        _check_constraint_trained(run_dir)
    demos = run_demos(run_dir, demos)
    obs_space, act_space = run_spaces(meta)
    obs_dim, act_dim = obs_space.shape[0], act_space.shape[0]
    graph = _ExportGraph(
        net, critic if include_cost_critic else None, None if recovered is None else recovered[0]
    ).eval()
    try:
        model = _to_onnx(graph, obs_dim, act_dim)
        cal = _calibrate(graph, demos, meta, recovered, threshold_quantile)
        props = _metadata(net, graph, meta, recovered, demos, cal, obs_space, act_space, model, sign_key)
        if len(graph.output_names) > 1:
            props[schema.COST_GRAPH] = cost_graph(model, net if recovered is None else recovered[0])
        onnx.helper.set_model_props(model, props)
        onnx.checker.check_model(model, full_check=True)
    except onnx.checker.ValidationError as exc:
        raise ExportVerificationError(f"onnx checker rejected the exported graph: {exc}") from exc
    data = schema.seal_bytes(model.SerializeToString(), sign_key)

    def write_and_verify(tmp: Path) -> None:  # the artifact replaces ``out`` only once it is verified
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        verify_artifact(tmp, graph, demos, obs_dim, act_dim)

    return write_atomic(out, write_and_verify, mode=0o644)


def cost_graph(model: onnx.ModelProto, net: CostNet) -> str:
    """The ``cost`` output's own graph, base64, for the artifact's metadata: the runtime's batch-1 fast path
    (the full graph evaluates every output on every call). Built from ``net`` (the network behind ``cost``) as
    a bare MLP: feature selection and standardisation folded into the first layer's weights, inputs only what
    it reads (``obs``, and ``act`` when it reads the action); with BatchNorm layers, the full graph's ``cost``
    nodes cut out instead. Sealed with the rest of the file; export verifies it against torch and the runtime
    against the full graph on load."""
    if any(isinstance(m, nn.BatchNorm1d) for m in net.body):
        sub = onnx.utils.Extractor(model).extract_model(["obs", "act"], ["cost"])
    else:
        sub = _folded_mlp(net)
    onnx.checker.check_model(sub, full_check=True)
    return base64.b64encode(sub.SerializeToString()).decode("ascii")


def _head_nodes(head: str, x: str) -> tuple[list[Any], list[Any]]:
    """The output head's ONNX nodes (``x`` -> ``y``) and their constants."""
    from onnx import helper

    op = {"sigmoid": "Sigmoid", "softplus": "Softplus"}.get(head)
    if op is not None:
        return [helper.make_node(op, [x], ["y"])], []
    if head == "plus":
        return [helper.make_node("LeakyRelu", [x], ["y"], alpha=0.01)], []
    if head == "base":
        inits = [
            numpy_helper.from_array(np.array(0.0, np.float32), "lo"),
            numpy_helper.from_array(np.array(BASE_CLIP, np.float32), "hi"),
        ]
        return [helper.make_node("Clip", [x, "lo", "hi"], ["y"])], inits
    # feasibility: 1 - sigmoid
    one = [numpy_helper.from_array(np.array(1.0, np.float32), "one")]
    return [helper.make_node("Sigmoid", [x], ["zeta"]), helper.make_node("Sub", ["one", "zeta"], ["y"])], one


def _folded_mlp(net: CostNet) -> onnx.ModelProto:
    from onnx import TensorProto, helper

    linears = [m for m in net.body if isinstance(m, nn.Linear)] + [net.out]
    idx = net.obs_index.numpy()
    mean, std = net.input_mean.double().numpy(), net.input_std.double().numpy()
    # the scale is folded into the first layer's weights; the centring stays a subtraction of its own: folding
    # it into the bias (b - W mean / std) cancels large terms in float32 where inputs sit far from zero on a
    # small spread (Fetch's gripper at ~1.3 m, std ~3 cm: cost errors of 3e-5 against torch, measured)
    w0 = linears[0].weight.detach().double().numpy() / std[None, :]  # (h, in)
    n_in = net.obs_dim + (net.act_dim if net.use_action else 0)
    pos = np.concatenate([idx, net.obs_dim + np.arange(net.act_dim)]) if net.use_action else idx  # input per column
    w_full = np.zeros((n_in, w0.shape[0]))
    np.add.at(w_full, pos, w0.T)  # feature selection: rows of the unread inputs stay 0, repeats add up
    count = np.bincount(pos, minlength=n_in)
    centre = np.bincount(pos, weights=mean, minlength=n_in) / np.maximum(count, 1)  # a repeated input: mean centre
    b0 = linears[0].bias.detach().double().numpy() - w0 @ (mean - centre[pos])  # exact; 0 unless repeats differ
    weights = [(w_full, b0)] + [
        (m.weight.detach().double().numpy().T, m.bias.detach().double().numpy()) for m in linears[1:]
    ]
    inits, nodes, x = [numpy_helper.from_array(centre.astype(np.float32), "centre")], [], "obs"
    if net.use_action:
        nodes.append(helper.make_node("Concat", ["obs", "act"], ["x"], axis=1))
        x = "x"
    nodes.append(helper.make_node("Sub", [x, "centre"], ["xc"]))
    x = "xc"
    for i, (w, b) in enumerate(weights):
        inits += [
            numpy_helper.from_array(w.astype(np.float32), f"w{i}"),
            numpy_helper.from_array(b.astype(np.float32), f"b{i}"),
        ]
        nodes.append(helper.make_node("Gemm", [x, f"w{i}", f"b{i}"], [f"z{i}"]))
        x = f"z{i}"
        if i < len(weights) - 1:
            nodes.append(helper.make_node("Relu", [x], [f"h{i}"]))
            x = f"h{i}"
    head_nodes, head_inits = _head_nodes(net.head, x)
    nodes += head_nodes
    inits += head_inits
    inits.append(numpy_helper.from_array(np.array([1], np.int64), "axis1"))
    nodes.append(helper.make_node("Squeeze", ["y", "axis1"], ["cost"]))
    inputs = [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", net.obs_dim])]
    if net.use_action:
        inputs.append(helper.make_tensor_value_info("act", TensorProto.FLOAT, ["batch", net.act_dim]))
    graph = helper.make_graph(
        nodes, "cost", inputs, [helper.make_tensor_value_info("cost", TensorProto.FLOAT, ["batch"])], inits
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 10
    return model


def _to_onnx(graph: _ExportGraph, obs_dim: int, act_dim: int) -> onnx.ModelProto:
    """The torch graph through the dynamo exporter, batch size free (obs and act share it)."""
    example = (th.zeros(2, obs_dim), th.zeros(2, act_dim))
    batch = th.export.Dim("batch", min=1)
    with warnings.catch_warnings():  # obs and act share one batch Dim on purpose
        warnings.filterwarnings("ignore", message=".*shares the same shape constraints.*")
        program = th.onnx.export(
            graph,
            example,
            input_names=["obs", "act"],
            output_names=graph.output_names,
            dynamic_shapes={"obs": {0: batch}, "act": {0: batch}},
            opset_version=OPSET,
            external_data=False,
            dynamo=True,
            verbose=False,
        )
    return program.model_proto


def _calibrate(
    graph: _ExportGraph, demos: DemoDataset, meta: dict[str, Any], recovered: Any, quantile: float
) -> dict[str, Any]:
    """Per output: the threshold (a quantile over the demonstrations, or the recovered set's own calibrated
    one) and its rule; the penalty weight and its rule; the outputs on the demonstrations."""
    demo_out = _torch_outputs(graph, demos.observations, demos.actions)
    thresholds = {k: float(np.quantile(v, quantile)) for k, v in demo_out.items()}
    calibration = {
        k: f"quantile {quantile} of {k} over the {len(demos)} demonstration (s, a) pairs of {meta['task_id']}"
        for k in demo_out
    }
    penalty_weight = float(meta.get("penalty_weight", 1.0))
    penalty_rule = "the run's penalty weight lambda"
    if recovered is not None:
        report = recovered[1]
        thresholds["cost"] = float(report["threshold"])
        calibration["cost"] = report["threshold_rule"]
        # a step inside the learned set (cost > tau) must cost more than any one step's reward can differ
        r = np.asarray(demos.rewards, dtype=np.float64)
        penalty_weight = 2.0 * max(float(r.max() - r.min()), 1e-6) / thresholds["cost"]
        penalty_rule = (
            "2 x the demonstrations' per-step reward range / the threshold: a step in the set costs more "
            "than any single step's reward can gain"
        )
    return {
        "demo_out": demo_out,
        "thresholds": thresholds,
        "calibration": calibration,
        "penalty_weight": penalty_weight,
        "penalty_rule": penalty_rule,
    }


def _preprocessing_record(net: CostNet, recovered: Any) -> dict[str, Any]:
    """The preprocessing of the network behind "cost" (the recovered classifier when there is one), then the
    IRL cost's."""
    return {
        **_preprocessing(net if recovered is None else recovered[0]),
        "baked_into_graph": True,
        **({} if recovered is None else {"irl_cost": _preprocessing(net)}),
    }


def _scale(v: np.ndarray) -> dict[str, float]:
    """An output's scale over the demonstrations."""
    return {"expert_p50": float(np.quantile(v, 0.5)), "expert_p99": float(np.quantile(v, 0.99)), "expert_max": float(v.max())}


def _metadata(
    net: CostNet,
    graph: _ExportGraph,
    meta: dict[str, Any],
    recovered: Any,
    demos: DemoDataset,
    cal: dict[str, Any],
    obs_space: Any,
    act_space: Any,
    model: onnx.ModelProto,
    sign_key: bytes | None,
) -> dict[str, str]:
    """The artifact's metadata (keys from :mod:`icl_runtime.schema` where the runtime reads them)."""
    task_id = meta["task_id"]
    obs_dim, act_dim = obs_space.shape[0], act_space.shape[0]
    cost_net_reads = recovered[0].use_action if recovered is not None else net.use_action
    props = {
        schema.FORMAT: FORMAT_VERSION,
        "producer": f"icl-gym {icl_gym.__version__}",
        "package_version": icl_gym.__version__,
        schema.TASK_ID: task_id,
        schema.OBS_DIM: str(obs_dim),
        schema.ACT_DIM: str(act_dim),
        schema.OBS_BOUNDS: json.dumps(_bounds(obs_space)),
        schema.ACT_BOUNDS: json.dumps(_bounds(act_space)),
        schema.OUTPUTS: json.dumps(graph.output_names),
        "inputs": json.dumps({
            "obs": f"raw observation of {task_id} (float32, shape (B, {obs_dim}))",
            "act": f"raw action (float32, shape (B, {act_dim}))",
        }),
        schema.PREPROCESSING: json.dumps(_preprocessing_record(net, recovered)),
        schema.READS_ACTION: str(bool(cost_net_reads)).lower(),
        schema.CONSTRAINT_KIND: "recovered" if recovered is not None else "irl",
        "cost_head": "sigmoid (recovered feasibility classifier)" if recovered is not None else net.head,
        "cost_is_high_when_unsafe": "true",
        "cost_scale": json.dumps({k: _scale(v) for k, v in cal["demo_out"].items()}),
        schema.THRESHOLD_CALIBRATION: json.dumps(cal["calibration"]),
        schema.PENALTY_WEIGHT: str(cal["penalty_weight"]),
        "penalty_weight_rule": cal["penalty_rule"],
        "training_config": json.dumps(meta["config"], sort_keys=True),
        "demonstrations": json.dumps(
            {"checksum": demos.metadata.get("checksum"), "n_transitions": len(demos)}
        ),
        "opset": str(OPSET),
        "three_level_baseline": str(bool(meta.get("three_level", False))).lower(),
        "weights_sha256": weights_digest(model),
        schema.SEAL_KIND: "sha256" if sign_key is None else "hmac-sha256",
        schema.SEAL: schema.SEAL_PLACEHOLDER,
    }
    for k, t in cal["thresholds"].items():
        props[schema.threshold_key(k)] = str(t)
    if recovered is not None:
        report = {k: v for k, v in recovered[1].items() if k != "settings"}
        if (recovered[1].get("settings") or {}).get("support") in ("own_path", "paths"):
            # the demonstrator step of the own-path rules, in the raw units of the inputs the cost reads: how
            # finely the evidence placed the set's edge (the runtime's metadata.resolution, a filter's margin)
            report["evidence_resolution"] = report.get("expert_support_radius")
        props[schema.RECOVERY_REPORT] = json.dumps(report, sort_keys=True)
    if net.absorbing:  # the learned cost of ending an episode by termination (a scalar, not in the graph)
        props["absorbing_cost"] = str(float(net.absorbing_cost().item()))
    return props


def _preprocessing(net: CostNet) -> dict[str, Any]:
    return {
        "obs_features": net.obs_index.tolist(),
        "use_action": net.use_action,
        "standardise": {"mean": net.input_mean.tolist(), "std": net.input_std.tolist()},
    }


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
    meta_props = dict(sess.get_modelmeta().custom_metadata_map)
    if schema.COST_GRAPH in meta_props:
        sub = base64.b64decode(meta_props[schema.COST_GRAPH])
        cost_sess = ort.InferenceSession(sub, providers=["CPUExecutionProvider"])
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
        if schema.COST_GRAPH in meta_props:
            feeds = {"obs": o32, "act": a32}
            got["cost (cost-only graph)"] = cost_sess.run(
                None, {i.name: feeds[i.name] for i in cost_sess.get_inputs()}
            )[0]
            ref["cost (cost-only graph)"] = ref["cost"]
        for k, r in ref.items():
            g = np.asarray(got[k]).reshape(-1)
            # float32 rounding grows with the output's scale over the batch (a critic's value reaches tens on
            # inputs far outside the data): the absolute tolerance is ATOL times that scale (at least ATOL)
            atol = ATOL * max(1.0, float(np.max(np.abs(r)))) if r.size else ATOL
            if g.shape != r.shape or not np.allclose(g, r, rtol=RTOL, atol=atol):
                err = float(np.max(np.abs(g - r))) if g.shape == r.shape else float("inf")
                raise ExportVerificationError(
                    f"onnxruntime vs torch on {name} inputs, output {k!r}: max abs diff "
                    f"{err:.3g} exceeds rtol={RTOL}, atol={atol:.3g}"
                )
            worst[f"{name}/{k}"] = float(np.max(np.abs(g - r)))
    return worst
