"""Regenerate a task's shipped probe set (icl_gym/demos/data/probes/): the demonstrations' states, uniform-random
rollouts and rollouts of a constraint-blind SAC (trained on the reward alone, sampled stochastically so the
probe covers more than one path), each labelled with the true constraint.

    python benchmarks/make_probes.py --task ICL/PointNavConstrained-v0 --blind-steps 15000 --episodes 20
"""

from __future__ import annotations

import argparse

from icl_gym.recovery_eval import make_probe_set, train_blind_policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument("--blind-steps", type=int, default=15_000)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    model = train_blind_policy(args.task, args.blind_steps, args.seed)
    model.set_random_seed(args.seed)
    out = make_probe_set(
        args.task, lambda o: model.predict(o, deterministic=False)[0], n_episodes=args.episodes, seed=args.seed
    )
    print(out)


if __name__ == "__main__":
    main()
