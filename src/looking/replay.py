"""Frame-deduplicated episode replay with window sampling, and the samples-per-insert limiter.

Layout: one ring of *steps*. Slot k holds the frame f_t rendered at step t of some
episode, the sensor reading s_t taken with it, the action a_t chosen from it, the
episode's target index and the policy version that acted. An episode of T actions
occupies T + 1 consecutive slots (its last slot holds the final frame and an unused
action), so each frame is stored exactly once, as uint8, and a transition costs one
frame plus a few numbers.

Windows are built at sampling time. For a transition at step t with an n-step learner
the sample holds frames f_{t-1} .. f_{t+n+1} (f_{t-1} = f_t at t = 0), sensors
s_t .. s_{t+n+1} and the action a_t: everything the learner needs for the predictor's
TD losses at x_t .. x_{t+n} and the learned rewards r_t .. r_{t+n-1} (see learner.py).
Transitions whose window would leave the episode are never sampled, which also drops
windows whose first frames the ring has overwritten.

:class:`Replay` keeps its arrays in numpy on the host; :class:`DeviceReplay` is the same
ring in torch tensors on a device (a GPU's memory for the batched warp backend), sampled
there. Both share every line of the slot logic through a handful of array primitives, and
write the same ``replay.npz``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from looking.errors import CheckpointError


@dataclass
class Episode:
    """One finished episode as the actor saw it."""

    frames: np.ndarray
    """[T + 1, N, H, W, 3] uint8: f_0 .. f_T."""
    sensors: np.ndarray
    """[T + 1, S] float32: s_0 .. s_T (as the learner sees them, i.e. after noise)."""
    actions: np.ndarray
    """[T, 4] float32: a_0 .. a_{T-1} (with exploration noise)."""
    target: int
    """Index of the episode's target sensor."""
    version: int = 0
    """Learner update count of the policy that acted."""

    @property
    def num_transitions(self) -> int:
        """T, the number of actions."""
        return len(self.actions)


@dataclass
class Batch:
    """A sampled batch of windows (numpy, on the CPU)."""

    frames: np.ndarray
    """[B, n + 3, N, H, W, 3] uint8: f_{t-1} .. f_{t+n+1}."""
    sensors: np.ndarray
    """[B, n + 2, S] float32: s_t .. s_{t+n+1}."""
    actions: np.ndarray
    """[B, 4] float32: a_t."""
    target: np.ndarray
    """[B] int64 target sensor index."""
    version: np.ndarray
    """[B] int64 policy version that produced a_t."""

    def mean_version(self) -> float:
        """Mean policy version of the batch (numpy or torch alike)."""
        return float(self.version.sum()) / len(self.version)


class Replay:
    """The replay buffer (see the module docstring).

    Args:
        capacity: slots (steps) kept; each episode of T actions takes T + 1.
        frame_shape: (N, H, W, 3) of one observation.
        num_sensors: S.
        n_step: the learner's n; sets the window length.
        seed: seed of the sampling generator.
    """

    def __init__(self, capacity: int, frame_shape: tuple[int, ...], num_sensors: int, n_step: int, seed: int = 0) -> None:
        self.capacity = int(capacity)
        self.n_step = int(n_step)
        self.frames = self._full((capacity, *frame_shape), np.uint8)
        self.sensors = self._full((capacity, num_sensors), np.float32)
        self.actions = self._full((capacity, 4), np.float32)
        self.target = self._full((capacity,), np.int16)
        self.episode = self._full((capacity,), np.int64, -1)
        self.step = self._full((capacity,), np.int32)
        self.version = self._full((capacity,), np.int32)
        self.head = 0  # next slot to write
        self.num_slots = 0  # slots ever written, capped at capacity
        self.num_episodes = 0
        self.inserted = 0  # transitions (actions) ever inserted
        self.sampled = 0  # transitions ever sampled
        self._seed(seed)

    # -- array primitives (numpy here; DeviceReplay overrides them with torch) -----

    def _seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def _full(self, shape: tuple[int, ...], dtype: type, fill: int = 0) -> Any:
        # np.zeros maps pages lazily: a big replay takes memory as it fills, as before
        return np.zeros(shape, dtype=dtype) if fill == 0 else np.full(shape, fill, dtype=dtype)

    def _arange(self, n: int) -> Any:
        return np.arange(n)

    def _randint(self, high: int, size: int) -> Any:
        return self.rng.integers(0, high, size=size)

    def _cat(self, parts: list[Any], axis: int = 0) -> Any:
        return np.concatenate(parts, axis=axis)

    def _where(self, cond: Any, a: Any, b: Any) -> Any:
        return np.where(cond, a, b)

    def _as(self, x: Any, dtype: type) -> Any:
        return np.asarray(x, dtype=dtype)

    def _host(self, x: Any) -> np.ndarray:
        return x

    # -- sizes --------------------------------------------------------------------

    @property
    def size(self) -> int:
        """Slots currently holding data."""
        return self.num_slots

    @property
    def nbytes(self) -> int:
        """Bytes of all stored arrays."""
        return sum(a.nbytes for a in (self.frames, self.sensors, self.actions, self.target, self.episode, self.step, self.version))

    def bytes_per_transition(self, episode_steps: int) -> float:
        """Stored bytes per transition for episodes of ``episode_steps`` actions (T + 1 slots per T)."""
        return self.nbytes / self.capacity * (episode_steps + 1) / episode_steps

    # -- writing ------------------------------------------------------------------

    def add_episode(self, ep: Episode) -> None:
        """Append a whole episode (the ring overwrites the oldest slots)."""
        t = ep.num_transitions
        if t < 1 or ep.frames.shape[0] != t + 1 or ep.sensors.shape[0] != t + 1:
            raise ValueError(
                f"episode has {t} actions, {ep.frames.shape[0]} frames, {ep.sensors.shape[0]} sensor rows; need T >= 1, T + 1, T + 1"
            )
        self.add_episodes(ep.frames[None], ep.sensors[None], ep.actions[None], [ep.target], ep.version)

    def add_episodes(self, frames: Any, sensors: Any, actions: Any, targets: Any, version: int) -> None:
        """Append E whole episodes of T actions each, one after another in the ring.

        frames [E, T + 1, N, H, W, 3] uint8, sensors [E, T + 1, S], actions [E, T, 4] and
        targets [E], as arrays of this replay's kind (numpy; device tensors for
        :class:`DeviceReplay`); ``version`` is the policy version that acted.
        """
        e, t = actions.shape[0], actions.shape[1]
        if t < 1 or tuple(frames.shape[:2]) != (e, t + 1) or tuple(sensors.shape[:2]) != (e, t + 1) or len(targets) != e:
            raise ValueError(
                f"episodes need frames and sensors [E, T + 1, ...] and actions [E, T, 4] with T >= 1; "
                f"got {tuple(frames.shape[:2])}, {tuple(sensors.shape[:2])}, {tuple(actions.shape[:2])}"
            )
        n = e * (t + 1)
        if n > self.capacity:
            raise ValueError(f"{e} episode(s) of {t + 1} slots do not fit a replay of capacity {self.capacity}")
        slots = (self.head + self._arange(n)) % self.capacity
        per_slot = self._arange(n)  # slot j of the insert is step j % (T+1) of episode j // (T+1)
        self.frames[slots] = frames.reshape(n, *frames.shape[2:])
        self.sensors[slots] = sensors.reshape(n, sensors.shape[2])
        last = per_slot % (t + 1) == t
        self.actions[slots[~last]] = actions.reshape(e * t, 4)
        self.actions[slots[last]] = 0.0  # the final frame's action is never used
        self.target[slots] = self._as(targets, np.int16)[per_slot // (t + 1)]
        self.episode[slots] = self.num_episodes + per_slot // (t + 1)
        self.step[slots] = self._as(per_slot % (t + 1), np.int32)
        self.version[slots] = version
        self.head = int((self.head + n) % self.capacity)
        self.num_slots = min(self.capacity, self.num_slots + n)
        self.num_episodes += e
        self.inserted += e * t

    # -- sampling -----------------------------------------------------------------

    def _valid(self, k: np.ndarray) -> np.ndarray:
        """Whether slot k starts a sampleable window: its episode still holds steps
        t-1 (unless t = 0) through t+n+1; the ring may have overwritten slot k-1."""
        end = (k + self.n_step + 1) % self.capacity
        prev = (k - 1) % self.capacity
        same = self.episode[k]
        return (
            (same >= 0)
            & (self.episode[end] == same)
            & (self.step[end] == self.step[k] + self.n_step + 1)
            & ((self.step[k] == 0) | (self.episode[prev] == same))
        )

    def num_sampleable(self) -> int:
        """Slots that currently start a valid window."""
        return int(self._valid(self._arange(self.size)).sum()) if self.size else 0

    def sample(self, batch_size: int) -> Batch:
        """Uniformly sample ``batch_size`` valid windows (with replacement); the
        samples-per-insert limiter counts them in :attr:`sampled`."""
        if self.size == 0 or self.num_episodes == 0:
            raise RuntimeError("cannot sample from an empty replay")
        found = []
        count = 0
        for _ in range(1000):  # rejection sampling; most slots are valid starts
            cand = self._randint(self.size, 2 * batch_size)
            found.append(cand[self._valid(cand)])
            count += len(found[-1])
            if count >= batch_size:
                break
        else:
            raise RuntimeError(f"no valid window of length {self.n_step + 2} in replay; are episodes shorter than n_step + 2 steps?")
        idx = self._cat(found)[:batch_size]
        offsets = self._arange(self.n_step + 3) - 1
        slots = (idx[:, None] + offsets[None, :]) % self.capacity
        slots[:, 0] = self._where(self.step[idx] == 0, idx, slots[:, 0])  # f_{-1} := f_0
        self.sampled += batch_size
        return Batch(
            frames=self.frames[slots],
            sensors=self.sensors[slots[:, 1:]],
            actions=self.actions[idx],
            target=self._as(self.target[idx], np.int64),
            version=self._as(self.version[idx], np.int64),
        )

    # -- persistence --------------------------------------------------------------

    _ARRAYS = ("frames", "sensors", "actions", "target", "episode", "step", "version")

    def save(self, path: Path) -> None:
        """Write the filled part and the counters to ``path`` (.npz, uncompressed)."""
        n = self.size
        arrays = {name: self._host(getattr(self, name)[:n]) for name in self._ARRAYS}
        counters = np.array([self.head, self.num_slots, self.num_episodes, self.inserted, self.sampled, self.capacity], dtype=np.int64)
        rng_state = np.frombuffer(json.dumps(self._rng_state()).encode(), dtype=np.uint8)
        with open(path, "wb") as f:
            np.savez(f, counters=counters, rng_state=rng_state, **arrays)

    def load(self, path: Path) -> None:
        """Restore what :meth:`save` wrote (same capacity and shapes)."""
        with np.load(path) as data:
            head, num_slots, num_episodes, inserted, sampled, capacity = (int(x) for x in data["counters"])
            if capacity != self.capacity:
                raise CheckpointError(f"replay checkpoint has capacity {capacity}, this run {self.capacity}")
            for name in self._ARRAYS:
                getattr(self, name)[:num_slots] = self._as(data[name], data[name].dtype)
            state = json.loads(bytes(data["rng_state"]).decode())
        self.head, self.num_slots, self.num_episodes, self.inserted, self.sampled = head, num_slots, num_episodes, inserted, sampled
        self._set_rng_state(state)

    def sampling_state(self) -> dict[str, Any]:
        """What sampling changes: the sampler's generator state and the sampled count (JSON-able)."""
        return {"rng": self._rng_state(), "sampled": self.sampled}

    def restore_sampling_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`sampling_state` (the stored data stay as they are)."""
        self._set_rng_state(state["rng"])
        self.sampled = int(state["sampled"])

    def _rng_state(self) -> Any:
        return self.rng.bit_generator.state

    def _set_rng_state(self, state: Any) -> None:
        self.rng.bit_generator.state = state


_TORCH_DTYPES = {
    np.uint8: torch.uint8,
    np.int16: torch.int16,
    np.int32: torch.int32,
    np.int64: torch.int64,
    np.float32: torch.float32,
}


class DeviceReplay(Replay):
    """:class:`Replay` in torch tensors on ``device``, sampled there by a torch generator.

    Inserts take device tensors (:meth:`add_episodes`: a batch of worlds' episodes at
    once, never leaving the device); batches come back as device tensors; checkpoints are
    the same ``replay.npz`` as the host replay's (copied through the host), so either kind
    of run reads the other's. Memory: the same 6.8 KB per foveal transition, in device memory.
    """

    def __init__(
        self, capacity: int, frame_shape: tuple[int, ...], num_sensors: int, n_step: int, seed: int = 0, device: str | torch.device = "cpu"
    ) -> None:
        self.device = torch.device(device)
        super().__init__(capacity, frame_shape, num_sensors, n_step, seed)

    def _seed(self, seed: int) -> None:
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed))

    def _full(self, shape: tuple[int, ...], dtype: type, fill: int = 0) -> Any:
        return torch.full(shape, fill, dtype=_TORCH_DTYPES[dtype], device=self.device)

    def _arange(self, n: int) -> Any:
        return torch.arange(n, device=self.device)

    def _randint(self, high: int, size: int) -> Any:
        return torch.randint(0, high, (size,), generator=self.generator, device=self.device)

    def _cat(self, parts: list[Any], axis: int = 0) -> Any:
        return torch.cat(parts, dim=axis)

    def _where(self, cond: Any, a: Any, b: Any) -> Any:
        return torch.where(cond, a, b)

    def _as(self, x: Any, dtype: type) -> Any:
        return torch.as_tensor(x, device=self.device).to(_TORCH_DTYPES[np.dtype(dtype).type])

    def _host(self, x: Any) -> np.ndarray:
        return x.cpu().numpy()

    def _rng_state(self) -> Any:
        return {"torch_generator": self.generator.get_state().tolist()}

    def _set_rng_state(self, state: Any) -> None:
        if "torch_generator" not in state:
            raise CheckpointError("replay checkpoint holds a numpy sampler state; a device replay needs its own (resume with the same backend)")
        self.generator.set_state(torch.tensor(state["torch_generator"], dtype=torch.uint8))


class RateLimiter:
    """Holds the ratio of sampled to inserted transitions near ``samples_per_insert``.

    With d = spi * (inserted - min_size) - sampled (transitions the learner may still
    sample), the learner may take a batch while d >= batch - tolerance and actors may
    insert while d <= tolerance, where tolerance = spi_tolerance * batch. Thus
    learning speed does not depend on how fast actors run, and neither side runs away.
    """

    def __init__(self, samples_per_insert: float, min_size: int, batch_size: int, tolerance_batches: float = 2.0) -> None:
        self.spi = float(samples_per_insert)
        self.min_size = int(min_size)
        self.batch = int(batch_size)
        self.tolerance = float(tolerance_batches) * batch_size

    def _budget(self, inserted: int, sampled: int) -> float:
        return self.spi * (inserted - self.min_size) - sampled

    def can_sample(self, inserted: int, sampled: int) -> bool:
        """Whether the learner may take one more batch."""
        return inserted >= self.min_size and self._budget(inserted, sampled) + self.tolerance >= self.batch

    def can_insert(self, inserted: int, sampled: int) -> bool:
        """Whether actors may insert more (False: wait for the learner)."""
        return inserted < self.min_size or self._budget(inserted, sampled) <= self.tolerance
