"""The in-process run's acting in a child process: its environments and its actor, stepped
there while the learner updates here (``RunConfig.acting = "process"``).

A thread shares the GIL with the learner, whose small CPU operators need it often; a child
process does not. The child is started with ``spawn`` and builds the run's environments and
an agent network of its own from the run's config, seeded as the in-process trainer seeds
its own (environment i with ``seed * 1000 + i``, the exploration noise with ``seed + 2``).
For each episode the trainer sends the policy's weights (taken before the iteration's
updates, as with the acting thread) and the index of the environment; the child plays the
episode and sends it back. Its generators' states come back for checkpoints and go in on
resume, so a run acting in a process is the same run as one acting in a thread or in line
with the same schedule (tested bit for bit with one torch thread).
"""

from __future__ import annotations

import logging
import signal
import time
from typing import Any

import numpy as np
import torch
import torch.multiprocessing as mp

from looking.replay import Episode

log = logging.getLogger(__name__)


def _child(conn: Any, cfg_dict: dict[str, Any]) -> None:
    """The child's loop: build environments and actor, then serve commands until ``close``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the trainer's to handle: it checkpoints and closes us
    torch.set_num_threads(1)
    from looking.config import run_config_from_dict
    from looking.curriculum import reset_options
    from looking.env.gym import LookAtEnv
    from looking.learner import build_networks
    from looking.training.actor import run_episode, training_actor

    cfg = run_config_from_dict(cfg_dict)
    envs = [LookAtEnv(cfg.env) for _ in range(cfg.num_envs)]
    for i, env in enumerate(envs):
        env.reset(seed=cfg.seed * 1000 + i)
    _, agent = build_networks(cfg)
    agent.to(memory_format=torch.channels_last)  # as the learner's agent, whose copy a thread would act with
    actor = training_actor(agent, cfg, np.random.default_rng(cfg.seed + 2))
    conn.send(("ready", None))
    try:
        while True:
            command, payload = conn.recv()
            if command == "play":
                weights, version, index = payload
                agent.load_state_dict(weights)
                t0 = time.perf_counter()
                episode, _ = run_episode(envs[index], actor, explore=True, version=version, options=reset_options(cfg, version))
                conn.send(("episode", (episode, (t0, time.perf_counter()))))
            elif command == "state":
                conn.send(("state", {"actor_rng": actor.rng.bit_generator.state, "env_rngs": [e.np_random.bit_generator.state for e in envs]}))
            elif command == "restore":
                actor.rng.bit_generator.state = payload["actor_rng"]
                for env, state in zip(envs, payload["env_rngs"]):
                    env.reset(seed=0)  # creates the generator; its state is replaced next
                    env.np_random.bit_generator.state = state
                conn.send(("restored", None))
            elif command == "close":
                break
    finally:
        for env in envs:
            env.close()


class ActingProcess:
    """A child process that plays the run's episodes (see the module docstring).

    Args:
        cfg_dict: the run's config as a dict (``config_to_dict``).
        start_timeout_s: seconds to wait for the child to build its environments.
    """

    def __init__(self, cfg_dict: dict[str, Any], start_timeout_s: float = 300.0) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child_conn = ctx.Pipe()
        self._proc = ctx.Process(target=_child, args=(child_conn, cfg_dict), name="looking-acting", daemon=True)
        self._proc.start()
        child_conn.close()
        self._expect("ready", start_timeout_s)

    def _expect(self, kind: str, timeout_s: float | None = None) -> Any:
        if timeout_s is not None and not self._conn.poll(timeout_s):
            raise RuntimeError(f"the acting process did not answer within {timeout_s:.0f} s")
        try:
            got, payload = self._conn.recv()
        except EOFError:
            raise RuntimeError(f"the acting process died (exit code {self._proc.exitcode}); see its output above") from None
        if got != kind:
            raise RuntimeError(f"the acting process answered {got!r}, expected {kind!r}")
        return payload

    def play(self, weights: dict[str, torch.Tensor], version: int, env_index: int) -> tuple[Episode, tuple[float, float]]:
        """Play one episode with ``weights`` in environment ``env_index``; the episode and the
        (start, end) of its playing on the system-wide monotonic clock."""
        self._conn.send(("play", (weights, version, env_index)))
        return self._expect("episode")

    def state(self) -> dict[str, Any]:
        """The child's generator states (``actor_rng``, ``env_rngs``), for a checkpoint."""
        self._conn.send(("state", None))
        return self._expect("state")

    def restore(self, state: dict[str, Any]) -> None:
        """Set the child's generator states from a checkpoint's."""
        self._conn.send(("restore", state))
        self._expect("restored")

    def close(self) -> None:
        """Stop the child (idempotent)."""
        if self._proc is None:
            return
        try:
            if self._proc.is_alive():
                self._conn.send(("close", None))
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=5)
        self._conn.close()
        self._proc = None
