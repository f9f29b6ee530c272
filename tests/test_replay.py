"""Replay windows across episode boundaries and ring wrap-around; the rate limiter."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from looking.replay import DeviceReplay, Episode, RateLimiter, Replay


def numbered_episode(episode_id: int, steps: int, target: int = 0) -> Episode:
    """Frames and sensors encode (episode, step) so windows can be checked exactly."""
    frames = np.zeros((steps + 1, 1, 2, 2, 3), dtype=np.uint8)
    frames[:, 0, 0, 0, 0] = episode_id
    frames[:, 0, 0, 0, 1] = np.arange(steps + 1)
    sensors = np.stack([np.full(steps + 1, episode_id), np.arange(steps + 1)], axis=1).astype(np.float32)
    actions = np.stack([np.full(steps, episode_id), np.arange(steps), np.zeros(steps), np.zeros(steps)], axis=1).astype(np.float32)
    return Episode(frames=frames, sensors=sensors, actions=actions, target=target, version=episode_id)


def check_windows(replay: Replay, n_step: int, batch: int = 512) -> set[tuple[int, int]]:
    b = replay.sample(batch)
    if isinstance(replay, DeviceReplay):
        assert all(isinstance(x, torch.Tensor) and x.device == replay.device for x in (b.frames, b.sensors, b.actions, b.target))
        b = type(b)(*(x.cpu().numpy() for x in (b.frames, b.sensors, b.actions, b.target, b.version)))
    seen = set()
    for frames, sensors, action, version in zip(b.frames, b.sensors, b.actions, b.version):
        ep, t = int(action[0]), int(action[1])
        seen.add((ep, t))
        assert version == ep
        steps = frames[:, 0, 0, 0, 1].astype(int)
        eps = frames[:, 0, 0, 0, 0].astype(int)
        assert np.all(eps == ep)  # never crosses into another episode
        expected = [max(t - 1, 0)] + list(range(t, t + n_step + 2))  # f_{t-1} = f_0 at t = 0
        assert list(steps) == expected
        assert list(sensors[:, 1].astype(int)) == list(range(t, t + n_step + 2))
    return seen


@pytest.mark.parametrize("n_step", [1, 3])
def test_windows_stay_inside_episodes(n_step):
    replay = Replay(1000, (1, 2, 2, 3), 2, n_step, seed=0)
    for ep in range(5):
        replay.add_episode(numbered_episode(ep, steps=10))
    seen = check_windows(replay, n_step)
    # every start t in [0, T - n - 1] of every episode is sampleable, nothing else
    assert seen == {(ep, t) for ep in range(5) for t in range(0, 10 - n_step)}
    assert replay.num_sampleable() == 5 * (10 - n_step)


def test_ring_wrap_around_drops_overwritten_windows():
    n_step = 2
    replay = Replay(50, (1, 2, 2, 3), 2, n_step, seed=1)
    for ep in range(9):  # 9 episodes of 11 slots into 50: wraps more than once
        replay.add_episode(numbered_episode(ep, steps=10))
    assert replay.size == 50 and replay.inserted == 90
    seen = check_windows(replay, n_step, batch=2000)
    episodes = {ep for ep, _ in seen}
    # the 4 newest episodes are whole (44 slots); the 5th newest lost its first steps
    assert {5, 6, 7, 8} <= episodes and max(episodes) == 8 and min(episodes) >= 4
    # episode 8 overwrote slots 38..48; of episode 4 only step 5 (slot 49) and steps 6..10
    # (slots 0..4) survive, and step 5 lost its previous frame: windows start at t >= 6
    # (check_windows above verified that no window mixes episodes)
    assert all(t >= 6 for ep, t in seen if ep == 4)


def test_bytes_per_transition_goal_foveal():
    replay = Replay(2000, (5, 21, 21, 3), 5, 3)
    frame = 5 * 21 * 21 * 3
    assert replay.bytes_per_transition(60) <= 1.1 * frame


def test_save_load_roundtrip(tmp_path):
    a = Replay(60, (1, 2, 2, 3), 2, 1, seed=3)
    for ep in range(7):
        a.add_episode(numbered_episode(ep, steps=10))
    a.sample(5)
    a.save(tmp_path / "r.npz")
    b = Replay(60, (1, 2, 2, 3), 2, 1, seed=99)
    b.load(tmp_path / "r.npz")
    x, y = a.sample(16), b.sample(16)
    assert np.array_equal(x.frames, y.frames) and np.array_equal(x.actions, y.actions)
    assert (a.inserted, a.sampled, a.head) == (b.inserted, b.sampled, b.head)


def test_bad_episode_is_rejected_and_leaves_replay_unchanged():
    replay = Replay(100, (1, 2, 2, 3), 2, 1)
    bad = numbered_episode(0, 5)
    bad.frames = bad.frames[:-1]
    with pytest.raises(ValueError, match="frames"):
        replay.add_episode(bad)
    assert replay.size == 0 and replay.inserted == 0
    with pytest.raises(RuntimeError, match="empty"):
        replay.sample(4)


def test_rate_limiter_holds_the_ratio():
    limiter = RateLimiter(samples_per_insert=4.0, min_size=100, batch_size=16, tolerance_batches=2.0)
    inserted = sampled = 0
    rng = np.random.default_rng(0)
    ratios = []
    for _ in range(500):
        # actors and learner race at random speeds; each does what the limiter allows
        for _ in range(rng.integers(0, 4)):
            if limiter.can_insert(inserted, sampled):
                inserted += 10
        for _ in range(rng.integers(0, 8)):
            if limiter.can_sample(inserted, sampled):
                sampled += 16
        if inserted > 1000:
            ratios.append(sampled / (inserted - 100))
    assert not limiter.can_sample(99, 0)  # nothing before min_size
    assert abs(np.mean(ratios[-100:]) - 4.0) < 0.4
    budget = 4.0 * (inserted - 100) - sampled
    assert -2 * 16 - 16 <= budget <= 2 * 16 + 4.0 * 10  # within the tolerance either way


def _stacked(episodes: list[Episode]) -> tuple[torch.Tensor, ...]:
    return tuple(torch.as_tensor(np.stack([getattr(e, f) for e in episodes])) for f in ("frames", "sensors", "actions"))


def test_device_replay_holds_what_the_host_replay_holds_through_wrap_around(tmp_path):
    """Batched device inserts (several worlds' episodes at once) give the host replay's
    slots exactly, its windows stay inside episodes, and checkpoints load across both kinds."""
    n_step = 2
    host = Replay(50, (1, 2, 2, 3), 2, n_step, seed=1)
    dev = DeviceReplay(50, (1, 2, 2, 3), 2, n_step, seed=1, device="cpu")
    for first in range(0, 9, 3):  # 3 worlds' episodes per insert; 9 x 11 slots wrap a ring of 50
        group = [numbered_episode(ep, steps=10, target=ep % 3) for ep in range(first, first + 3)]
        for ep in group:
            host.add_episode(ep)
        frames, sensors, actions = _stacked(group)
        dev.add_episodes(frames, sensors, actions, torch.tensor([e.target for e in group]), version=first)
        dev.version[(dev.head - 33 + torch.arange(33)) % 50] = torch.tensor([e.version for e in group]).repeat_interleave(11).int()
    for name in Replay._ARRAYS:
        np.testing.assert_array_equal(getattr(dev, name).numpy(), getattr(host, name), err_msg=name)
    assert (dev.head, dev.inserted, dev.num_episodes, dev.num_sampleable()) == (
        host.head,
        host.inserted,
        host.num_episodes,
        host.num_sampleable(),
    )
    seen = check_windows(dev, n_step, batch=2000)
    assert seen == check_windows(host, n_step, batch=2000)
    dev.save(tmp_path / "replay.npz")
    again = DeviceReplay(50, (1, 2, 2, 3), 2, n_step, seed=99, device="cpu")
    again.load(tmp_path / "replay.npz")
    assert torch.equal(again.sample(64).frames, dev.sample(64).frames)  # the sampler's state came back too
    with pytest.raises(ValueError, match="fit"):
        frames, sensors, actions = _stacked([numbered_episode(0, steps=10)] * 5)
        dev.add_episodes(frames, sensors, actions, torch.zeros(5), version=0)


@pytest.mark.parametrize("kind", ["host", "device"])
def test_the_sampling_state_restores_the_next_batches_and_the_count(kind):
    """A predictor-only job checkpoints only what sampling changes (its episodes are
    written once): restoring that state on a replay of the same episodes gives the next
    batches and the sampled count of the original, on either kind of replay."""

    def filled(seed: int) -> Replay:
        episodes = [numbered_episode(ep, steps=10) for ep in range(4)]
        if kind == "host":
            replay = Replay(80, (1, 2, 2, 3), 2, 2, seed=seed)
            for ep in episodes:
                replay.add_episode(ep)
            return replay
        replay = DeviceReplay(80, (1, 2, 2, 3), 2, 2, seed=seed, device="cpu")
        replay.add_episodes(*_stacked(episodes), torch.zeros(4), version=0)
        return replay

    original = filled(seed=3)
    original.sample(16)
    state = json.loads(json.dumps(original.sampling_state()))  # as a checkpoint stores it
    copy = filled(seed=77)
    copy.restore_sampling_state(state)
    assert copy.sampled == original.sampled == 16
    for _ in range(3):
        a, b = original.sample(16).frames, copy.sample(16).frames
        assert np.array_equal(np.asarray(a), np.asarray(b))
