"""Probe: does the predictor learn faster from cpu-demo's views with a higher learning rate or
random-shift augmentation (and, for the foveal camera, which scales to shift)? Predictors
trained alone (compare_views) on Random views and on the Blind pose, scored on the same
held-out hand motions; prints JSON, one line per variant.

    python scripts/probe_predictor.py --episodes 150 --updates 2000 [--whole-sphere]
    python scripts/probe_predictor.py --camera foveal --variants 3e-4:0,3e-4:2:all,3e-4:2:widest
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import torch

from looking.config import PRESETS, AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
from looking.evaluation.baselines import BLIND_POSE
from looking.evaluation.predictor_only import compare_views


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--updates", type=int, default=2000)
    parser.add_argument("--eval-episodes", type=int, default=24)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--whole-sphere", action="store_true", help="the default (paper's) reset instead of cpu-demo's frontal one")
    parser.add_argument("--camera", default="conventional", choices=("conventional", "foveal"))
    parser.add_argument("--no-blind", action="store_true", help="train the Random predictor only (variants are then compared on its paired end L)")
    parser.add_argument(
        "--variants", default="3e-4:0,1e-3:0,3e-4:2,1e-3:2", help="comma-separated learning_rate:augment_shift[:all|widest]"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    demo = PRESETS["cpu-demo"].env
    reset = {} if args.whole_sphere else {k: getattr(demo, k) for k in ("reset_azimuth", "reset_elevation", "reset_distance", "reset_yaw")}
    env = EnvConfig(camera=CameraConfig(kind=args.camera), target_sensors=("wrist_flexion",), **reset)
    for variant in args.variants.split(","):
        lr, shift, *scales = variant.split(":")
        scales = scales[0] if scales else "all"
        cfg = RunConfig(
            env=env,
            predictor=PredictorConfig(learning_rate=float(lr), torso_channels=(8, 16, 16), mlp=(128,), augment_shift=int(shift), augment_scales=scales),
            agent=AgentConfig(n_step=1, torso_channels=(4,), policy_mlp=(8,), critic_mlp=(8,)),
            replay=ReplayConfig(capacity=20_000, batch_size=32, min_size=100),
        )
        t0 = time.time()
        r = compare_views(
            dataclasses.replace(cfg), {"random": None} if args.no_blind else {"random": None, "blind": BLIND_POSE}, args.episodes, args.updates, args.eval_episodes, seed=args.seed
        )
        print(
            json.dumps(
                {
                    "lr": float(lr),
                    "augment_shift": int(shift),
                    "augment_scales": scales,
                    "camera": args.camera,
                    "episodes": args.episodes,
                    "updates": args.updates,
                    "whole_sphere": args.whole_sphere,
                    "summary": {k: v["end_L"] for k, v in r["summary"].items()},
                    "random_minus_blind": r["paired"].get("random-blind"),
                    "random_end_L": r["per_method"]["random"]["end_L"],
                    "seconds": round(time.time() - t0),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
