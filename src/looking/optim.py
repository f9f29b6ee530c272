"""The optimizer pieces every network's update shares: Adam, gradient clipping, Polyak averaging."""

from __future__ import annotations

import torch
from torch import nn


def adam(params: object, lr: float) -> torch.optim.Adam:
    """Adam over ``params`` with the multi-tensor (``foreach``) loop. Why not torch's CPU
    default, the per-tensor loop: at the demo's sizes (34 to 42 small tensors) that loop's
    Python overhead is most of an optimizer step, and the multi-tensor one takes about 2/3 of
    its time with the same parameters bit for bit (docs/benchmarks.md, "Adam's loop")."""
    return torch.optim.Adam(params, lr=lr, foreach=True)


def clip_grads(params: object, max_norm: float | None) -> float:
    """Clip the gradient norm of ``params`` to ``max_norm`` (None: only measure); returns the norm."""
    params = [p for p in params if p.grad is not None]
    if not params:
        return 0.0
    if max_norm is None:
        return float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(p.grad) for p in params])))
    return float(torch.nn.utils.clip_grad_norm_(params, max_norm))


@torch.no_grad()
def polyak_(average: nn.Module, online: nn.Module, rate: float) -> None:
    """Move every parameter of ``average`` toward ``online``'s by ``rate`` (in place):
    ``average <- average + rate * (online - average)``, Polyak averaging. The D4PG targets
    and the evaluation-only weight average (``AgentConfig.eval_ema_rate``) both move so."""
    for p_avg, p in zip(average.parameters(), online.parameters()):
        p_avg.lerp_(p, rate)
