"""Runtime cost: cost-model latency at batch 1 (p50, p99), throughput at large batch, filter decision latency,
beside the model's FLOP floor.

    python benchmarks/runtime_latency.py --model export/pointnav_constraint.onnx

Writes ``results/runtime_latency.json``. ``cost()`` runs the artifact's embedded cost-only graph where it has one
(``cost_only_graph``); ``batch1_session_run_us`` is the full graph (every output) through the bare session. The floor: the MLP's multiply-adds (2 FLOPs each) divided by a
measured matmul rate (numpy float32 512x512 GEMM on this machine, same run, numpy's BLAS threads). The filter
is timed with a one-step numpy kinematic predictor (the 2-D artifact reads no action).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import onnx
from onnx import numpy_helper

from icl_runtime import LearnedConstraint, SafetyFilter

from _common import write_result


class KinematicModel:
    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        vel = 0.5 * obs[2:4] + 0.5 * actions
        return np.concatenate([obs[:2] + 0.05 * vel, vel], axis=1)


def percentile_us(samples: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(samples) * 1e6, q))


def model_flops(path: str) -> int:
    """2 x multiply-adds of the graph's 2-D weight matrices, per sample."""
    model = onnx.load(path)
    return int(
        sum(2 * np.prod(numpy_helper.to_array(t).shape) for t in model.graph.initializer if len(t.dims) == 2)
    )


def gemm_rate() -> float:
    a = np.random.default_rng(0).standard_normal((512, 512)).astype(np.float32)
    best = 0.0
    for _ in range(20):
        t0 = time.perf_counter()
        a @ a
        best = max(best, 2 * 512**3 / (time.perf_counter() - t0))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", required=True)
    ap.add_argument("--n", type=int, default=5000)
    ap.add_argument("--batch", type=int, default=4096)
    args = ap.parse_args()
    c = LearnedConstraint.load(args.model, threads=1)
    rng = np.random.default_rng(0)
    o1, a1 = (
        rng.normal(size=(1, c.obs_dim)).astype(np.float32),
        rng.uniform(-1, 1, (1, c.act_dim)).astype(np.float32),
    )
    raw = {"obs": o1, "act": a1}
    for _ in range(200):
        c.session.run(None, raw)
    ort_t, api_t = [], []
    for _ in range(args.n):
        t0 = time.perf_counter()
        c.session.run(None, raw)
        ort_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        c.cost(o1[0], a1[0])
        api_t.append(time.perf_counter() - t0)
    ob = rng.normal(size=(args.batch, c.obs_dim)).astype(np.float32)
    ab = rng.uniform(-1, 1, (args.batch, c.act_dim)).astype(np.float32)
    bt = []
    for _ in range(50):
        t0 = time.perf_counter()
        c.session.run(None, {"obs": ob, "act": ab})
        bt.append(time.perf_counter() - t0)
    throughput = args.batch / statistics.median(bt)
    # the 2-D artifact reads no action: the filter looks one step ahead through a numpy kinematic model
    f = SafetyFilter(c, threshold=float(np.median(c.cost(ob[:512], ab[:512]))), predictor=KinematicModel())
    dec_t, active, by_kind = [], 0, {True: [], False: []}
    for i in range(1000):
        t0 = time.perf_counter()
        d = f(ob[i].astype(np.float64), ab[i].astype(np.float64))
        dec_t.append(time.perf_counter() - t0)
        active += d.active
        by_kind[bool(d.active)].append(dec_t[-1])
    flops = model_flops(args.model)
    rate = gemm_rate()
    floor_s = flops / rate
    res = {
        "model": args.model,
        "flops_per_sample": flops,
        "gemm_flops_per_s_numpy": rate,
        "floor_us_per_sample": floor_s * 1e6,
        "batch1_session_run_us": {"p50": percentile_us(ort_t, 50), "p99": percentile_us(ort_t, 99)},
        "batch1_cost_api_us": {"p50": percentile_us(api_t, 50), "p99": percentile_us(api_t, 99)},
        "large_batch": {
            "batch": args.batch,
            "samples_per_s": throughput,
            "us_per_sample": 1e6 / throughput,
            "ratio_to_floor": (1 / throughput) / floor_s,
        },
        "filter_decision_us": {
            "p50": percentile_us(dec_t, 50),
            "p99": percentile_us(dec_t, 99),
            "interventions": active,
            "decisions": 1000,
            "candidates": f.n_candidates,
            "p50_passed_unchanged": percentile_us(by_kind[False], 50),
            "p50_intervening": percentile_us(by_kind[True], 50),
        },
        "cost_only_graph": c._cost_session is not None,
    }
    write_result("runtime_latency.json", res)
    print(res)


if __name__ == "__main__":
    main()
