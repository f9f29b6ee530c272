"""How often a subject is in view at reset, measured as docs/environment.md measures the hand's:
the conventional 90-degree camera, the default reset (yaw within a half turn), no rendering.
Prints, per subject, the fraction of resets with some key body in view and with each default
target in view (with its binomial standard error), as JSON.

    python experiments/subject_in_view.py --subjects shadow_hand fetch_gripper humanoid --resets 3000
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from looking.config import CameraConfig, EnvConfig
from looking.env.subjects import SUBJECTS, with_default_targets
from looking.env.task import LookAtTask


def in_view(subject: str, resets: int, camera: str = "conventional") -> dict:
    """Fractions of ``resets`` resets (seeds 0..resets-1) with the subject and each target in view."""
    cfg = with_default_targets(EnvConfig(subject=subject, camera=CameraConfig(kind=camera)))
    task = LookAtTask(cfg)
    body, targets = [], {name: [] for name in cfg.target_sensors}
    for seed in range(resets):
        for index, name in enumerate(cfg.target_sensors):
            # the target index draws no extra numbers: every target sees the same reset
            task.reset(np.random.default_rng(seed), target_index=index)
            info = task.info(task.sensor_values(), task.sensor_values())
            targets[name].append(bool(info["target_visible"][0]))
        body.append(bool(info["hand_in_view"]))
    task.close()

    def frac(v: list[bool]) -> dict:
        p = float(np.mean(v))
        return {"fraction": round(p, 4), "se": round(float(np.sqrt(p * (1 - p) / len(v))), 4)}

    return {"resets": resets, "camera": camera, "any_key_body": frac(body), "targets": {n: frac(v) for n, v in targets.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", nargs="+", default=list(SUBJECTS), choices=list(SUBJECTS))
    parser.add_argument("--resets", type=int, default=3000)
    args = parser.parse_args()
    print(json.dumps({s: in_view(s, args.resets) for s in args.subjects}, indent=2))


if __name__ == "__main__":
    main()
