"""Learner updates/s at cpu-demo's networks for n-step 1 and 3, with and without random-shift
augmentation, and bf16 autocast, timed in alternating blocks (docs/benchmarks.md).

    python scripts/bench_learner_variants.py THREADS
"""

import dataclasses
import sys
import time

import numpy as np
import torch

from looking.bench.learner import _replay_for
from looking.config import PRESETS
from looking.learner import Learner

torch.set_num_threads(int(sys.argv[1]))
base = PRESETS["cpu-demo"]
out = {}
variants = {
    "n1": {},
    "n3": {"n_step": 3},
    "n1aug": {"aug": 2},
    "n3aug": {"n_step": 3, "aug": 2},
    "n3aug_bf16": {"n_step": 3, "aug": 2, "bf16": True},
}
learners = {}
for name, v in variants.items():
    cfg = dataclasses.replace(
        base,
        agent=dataclasses.replace(base.agent, n_step=v.get("n_step", 1)),
        predictor=dataclasses.replace(base.predictor, augment_shift=v.get("aug", 0)),
        precision="bf16" if v.get("bf16") else "fp32",
    )
    learners[name] = (Learner(cfg, np.array([[-1, 1]] * 2, dtype=float)), _replay_for(cfg, 0))
el = {k: 0.0 for k in learners}
for rnd in range(4):
    for name, (learner, r) in learners.items():
        b = [r.sample(32) for _ in range(20)]
        t = time.perf_counter()
        for x in b:
            learner.step(x)
        if rnd:
            el[name] += time.perf_counter() - t
print({k: round(60 / v, 1) for k, v in el.items()})
