"""The learner: gradient isolation between losses, reward time indexing, NaN handling."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import torch

from looking.config import AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
from looking.learner import Learner, TrainingDiverged, prediction_errors
from looking.losses import categorical_td_loss
from looking.nets.impala import frames_to_input
from looking.presets import PRESETS
from looking.replay import Episode, Replay

BOUNDS = np.array([[0.0, 40.0], [-0.7, 0.5]])


def tiny_config(n_step: int = 2, **agent: object) -> RunConfig:
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="conventional", resolution=8), target_sensors=("little_finger_touch", "wrist_flexion")),
        predictor=PredictorConfig(torso_channels=(4, 4), mlp=(16,)),
        agent=AgentConfig(torso_channels=(4, 4), policy_mlp=(16,), critic_mlp=(16,), n_step=n_step, **agent),
        replay=ReplayConfig(capacity=500, batch_size=8, min_size=10),
    )


def random_episode(rng: np.random.Generator, steps: int = 12, target: int = 1, shape=(1, 8, 8, 3)) -> Episode:
    return Episode(
        frames=rng.integers(0, 256, (steps + 1, *shape), dtype=np.uint8),
        sensors=np.stack([rng.uniform(0, 40, steps + 1), rng.uniform(-0.7, 0.5, steps + 1)], axis=1).astype(np.float32),
        actions=rng.uniform(-1, 1, (steps, 4)).astype(np.float32),
        target=target,
    )


def filled_replay(cfg: RunConfig, episodes: int = 4, seed: int = 0) -> Replay:
    rng = np.random.default_rng(seed)
    replay = Replay(cfg.replay.capacity, (1, 8, 8, 3), 2, cfg.agent.n_step, seed=seed)
    for i in range(episodes):
        replay.add_episode(random_episode(rng, target=i % 2))
    return replay


def _snapshot(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _changed(before: list[torch.Tensor], module: torch.nn.Module) -> bool:
    return any(not torch.equal(a, b) for a, b in zip(before, module.parameters()))


def _twin_learners(batches: int, **agent: object) -> tuple[Learner, Learner, list]:
    """Two learners built under one torch seed, the second with ``agent``'s changes to
    AgentConfig, and ``batches`` batches of 8 from one replay."""
    replay = filled_replay(tiny_config())
    sampled = [replay.sample(8) for _ in range(batches)]
    torch.manual_seed(0)
    plain = Learner(tiny_config(), BOUNDS)
    torch.manual_seed(0)
    changed = Learner(tiny_config(**agent), BOUNDS)
    return plain, changed, sampled


def _learner_with_rates(cfg: RunConfig, predictor: float, critic: float, policy: float) -> Learner:
    cfg = dataclasses.replace(
        cfg,
        predictor=dataclasses.replace(cfg.predictor, learning_rate=predictor),
        agent=dataclasses.replace(cfg.agent, critic_lr=critic, policy_lr=policy),
    )
    return Learner(cfg, BOUNDS)


@pytest.mark.parametrize(
    "rates,moves",
    [
        ((1e-3, 0.0, 0.0), {"predictor"}),  # only the predictor learns: nothing of the agent moves
        ((0.0, 1e-3, 0.0), {"critic", "torso"}),  # the critic loss trains the shared torso, not the policy
        ((0.0, 0.0, 1e-3), {"policy"}),  # DPG goes through the critic but never moves it
    ],
)
def test_each_loss_moves_only_its_own_parameters(rates, moves):
    torch.manual_seed(0)
    cfg = tiny_config()
    batch = filled_replay(cfg).sample(8)
    learner = _learner_with_rates(cfg, *rates)
    parts = {"predictor": learner.predictor, "policy": learner.agent.policy, "critic": learner.agent.critic, "torso": learner.agent.torso}
    before = {name: _snapshot(module) for name, module in parts.items()}
    learner.step(batch)
    changed = {name for name, module in parts.items() if _changed(before[name], module)}
    assert changed == moves


@pytest.mark.parametrize("n_step", [1, 3])
def test_reward_time_indexing_on_a_hand_made_sequence(n_step):
    """r_{t+i} = -L^{target}_{t+i+1}: the error at the view the action led to."""
    torch.manual_seed(0)
    cfg = tiny_config(n_step=n_step)
    learner = Learner(cfg, BOUNDS)
    rng = np.random.default_rng(1)
    episode = random_episode(rng, steps=10, target=1)
    replay = Replay(200, (1, 8, 8, 3), 2, n_step, seed=3)
    replay.add_episode(episode)
    # L_j for every step j of the episode, computed directly from the whole sequence.
    frames = torch.from_numpy(episode.frames)
    prev = torch.cat([frames[:1], frames[:-1]])
    x = frames_to_input(torch.stack([prev, frames], 1), channels_last=True)
    both = prediction_errors(learner.predictor, x, torch.from_numpy(episode.sensors[1:]), learner.sup)
    errors = both.L[:, 1].numpy()
    batch = replay.sample(64)
    starts = np.array([np.where((episode.frames == b[1]).all(axis=(1, 2, 3, 4)))[0][0] for b in batch.frames])
    rewards = learner.rewards(batch).numpy()
    for t, r in zip(starts, rewards):
        assert t + n_step + 1 <= 10  # windows never leave the episode
        np.testing.assert_allclose(r, -np.minimum(errors[t + 1 : t + 1 + n_step], learner.sup.reward_bound), rtol=1e-4, atol=1e-5)
    assert len(set(starts)) > 3


def test_nan_loss_stops_with_a_clear_error():
    cfg = tiny_config()
    learner = Learner(cfg, BOUNDS)
    batch = filled_replay(cfg).sample(8)
    batch.sensors[:] = np.nan
    with pytest.raises(TrainingDiverged, match="predictor_loss became nan"):
        learner.step(batch)


def test_supports_follow_the_config():
    cfg = PRESETS["paper"]
    learner_sup = Learner(tiny_config(), BOUNDS).sup
    assert learner_sup.gamma_pred == pytest.approx(0.25)  # 0.5 ** (0.2 / 0.1)
    assert learner_sup.sensor_atoms.shape == (2, 51)
    assert learner_sup.sensor_atoms[0, -1].item() == pytest.approx(40.0 / 0.75)
    assert learner_sup.critic_atoms[0].item() == pytest.approx(-learner_sup.reward_bound / (1 - cfg.agent.gamma))
    assert learner_sup.critic_atoms[-1].item() == 0.0


def test_bf16_update_matches_fp32_closely():
    cfg = tiny_config()
    batch = filled_replay(cfg).sample(8)
    losses = {}
    for precision in ("fp32", "bf16"):
        torch.manual_seed(0)
        learner = Learner(dataclasses.replace(cfg, precision=precision), BOUNDS)
        losses[precision] = learner.step(batch)
    for key in ("predictor_loss", "critic_loss"):
        assert np.isfinite(losses["bf16"][key])
        assert losses["bf16"][key] == pytest.approx(losses["fp32"][key], rel=0.05), key


def test_L_is_the_td_loss_and_KL_is_L_minus_the_target_entropy():
    """The paper's L is the distributional TD loss value itself (a cross-entropy); KL = L - H(target) >= 0."""
    torch.manual_seed(0)
    cfg = tiny_config(n_step=1)
    learner = Learner(cfg, BOUNDS)
    episode = random_episode(np.random.default_rng(2), steps=8)
    frames = torch.from_numpy(episode.frames)
    x = frames_to_input(torch.stack([torch.cat([frames[:1], frames[:-1]]), frames], 1), channels_last=True)
    s_next = torch.from_numpy(episode.sensors[1:])
    errors = prediction_errors(learner.predictor, x, s_next, learner.sup)
    with torch.no_grad():
        logits = learner.predictor(x)
        atoms = learner.sup.sensor_atoms
        td = categorical_td_loss(logits[:-1], atoms, s_next, torch.full_like(s_next, learner.sup.gamma_pred), logits[1:], atoms)
    torch.testing.assert_close(errors.L, td, rtol=1e-5, atol=1e-5)
    assert torch.all(errors.KL >= -1e-5) and torch.all(errors.L - errors.KL >= -1e-5)
    # An untrained predictor is near uniform: its CE is near ln K, its KL much smaller.
    assert abs(float(errors.L.mean()) - math.log(cfg.predictor.num_atoms)) < 0.5
    assert float(errors.KL.mean()) < float(errors.L.mean()) - 1.0


def test_reward_bound_is_one_and_a_half_uniform_guesses():
    k = 51
    sup = Learner(tiny_config(), BOUNDS).sup
    assert sup.reward_bound == pytest.approx(1.5 * math.log(k))
    assert float(sup.critic_atoms[0]) == pytest.approx(-1.5 * math.log(k) / (1 - 0.95))
    assert Learner(tiny_config(reward_bound=2.0), BOUNDS).sup.reward_bound == 2.0


def test_augmented_learner_updates_and_its_reward_of_a_batch_is_unshifted():
    with pytest.raises(ValueError, match="augment_shift"):
        PredictorConfig(augment_shift=9)
    with pytest.raises(ValueError, match="augment_shift"):
        AgentConfig(augment_shift=-1)
    cfg = tiny_config()
    augmented_cfg = dataclasses.replace(
        cfg, predictor=dataclasses.replace(cfg.predictor, augment_shift=2), agent=dataclasses.replace(cfg.agent, augment_shift=1)
    )
    torch.manual_seed(0)
    plain = Learner(cfg, BOUNDS)
    torch.manual_seed(0)
    augmented = Learner(augmented_cfg, BOUNDS)
    batch = filled_replay(cfg).sample(8)
    # Learner.rewards (what the metrics and evaluation compute) never shifts
    assert torch.allclose(plain.rewards(batch), augmented.rewards(batch))
    torch.manual_seed(5)
    m_plain = plain.step(batch)
    torch.manual_seed(5)
    m_aug = augmented.step(batch)
    assert all(np.isfinite(m_aug[k]) for k in ("predictor_loss", "critic_loss", "policy_loss"))
    assert m_aug["predictor_loss"] != m_plain["predictor_loss"]  # the predictor saw shifted windows


def test_relabelled_losses_are_the_mean_of_each_targets_losses():
    """relabel_targets trains each transition once per target with that target's own reward:
    its critic and policy losses are the means of the losses the plain update computes with
    every transition's target set to sensor 0, then to sensor 1; its predictor loss is the
    plain one (the predictor does not depend on the target)."""
    cfg = tiny_config(n_step=2)
    relabel = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, relabel_targets=True))
    batch = filled_replay(cfg).sample(8)
    torch.manual_seed(0)
    learner = Learner(relabel, BOUNDS)
    state = copy.deepcopy(learner.state_dict())  # the step below changes the tensors in place
    both = _losses_of_one_step(learner, batch)
    per_target = []
    for target in (0, 1):
        plain = Learner(cfg, BOUNDS)
        plain.load_state_dict(state)
        forced = dataclasses.replace(batch, target=np.full_like(batch.target, target))
        per_target.append(_losses_of_one_step(plain, forced))
    for name in ("critic_loss", "policy_loss"):
        assert both[name] == pytest.approx((per_target[0][name] + per_target[1][name]) / 2, rel=1e-5), name
    assert both["predictor_loss"] == pytest.approx(per_target[0]["predictor_loss"], rel=1e-6)
    assert per_target[0]["critic_loss"] != pytest.approx(per_target[1]["critic_loss"], rel=1e-3)  # the targets differ


def _losses_of_one_step(learner: Learner, batch) -> dict[str, float]:
    metrics = learner.step(batch)
    return {k: metrics[k] for k in ("predictor_loss", "critic_loss", "policy_loss")}


def test_an_agent_that_cannot_learn_costs_only_the_predictor_update():
    """The Random and Geometric baselines (policy and critic rates 0): step() is the
    predictor's update alone, which is what the full update would have changed."""
    cfg = tiny_config()
    batch = filled_replay(cfg).sample(8)
    torch.manual_seed(0)
    frozen = _learner_with_rates(cfg, 1e-3, 0.0, 0.0)
    torch.manual_seed(0)
    alone = _learner_with_rates(cfg, 1e-3, 0.0, 0.0)
    assert not frozen.agent_learns and _learner_with_rates(cfg, 1e-3, 1e-4, 0.0).agent_learns
    agent_before = _snapshot(frozen.agent)
    torch.manual_seed(1)
    metrics = frozen.step(batch)
    torch.manual_seed(1)
    alone.predictor_step(batch)
    assert all(torch.equal(a, b) for a, b in zip(frozen.predictor.parameters(), alone.predictor.parameters()))
    assert not _changed(agent_before, frozen.agent) and frozen.updates == 1
    assert "predictor_loss" in metrics and "critic_loss" not in metrics


@pytest.mark.parametrize("has_bf16", [False, True])
def test_bf16_on_a_cpu_without_bf16_units_warns(monkeypatch, caplog, has_bf16):
    """bf16 autocast is emulated (slower than fp32) where the CPU lacks bf16 units: say so."""
    import looking.machine

    monkeypatch.setattr(looking.machine, "machine", lambda: {"cpu_bf16": has_bf16})
    with caplog.at_level("WARNING", logger="looking.learner"):
        Learner(dataclasses.replace(tiny_config(), precision="bf16"), BOUNDS)
    assert ("without bf16 units" in caplog.text) is not has_bf16


def test_weight_average_is_polyak_of_the_agent_and_changes_nothing_learned():
    """AgentConfig.eval_ema_rate: the average after each update is (1 - r) avg + r agent, and
    the networks learn the same bit for bit as without it (it only evaluates)."""
    rate = 0.25
    plain, kept, batches = _twin_learners(3, eval_ema_rate=rate)
    assert plain.agent_ema is None and "agent_ema" not in plain.state_dict()
    expected = _snapshot(kept.agent)  # the average starts at the initial weights
    for batch in batches:
        torch.manual_seed(1)
        plain.step(batch)
        torch.manual_seed(1)
        kept.step(batch)
        expected = [(1 - rate) * e + rate * p.detach() for e, p in zip(expected, kept.agent.parameters())]
    for a, b in zip(plain.state_dict()["agent"].values(), kept.state_dict()["agent"].values()):
        assert torch.equal(a, b)
    assert all(torch.equal(a, b) for a, b in zip(plain.predictor.parameters(), kept.predictor.parameters()))
    for e, p in zip(expected, kept.agent_ema.parameters()):
        torch.testing.assert_close(p, e)
        assert not p.requires_grad
    assert _changed([p.detach() for p in kept.agent.parameters()], kept.agent_ema)  # it lags the agent

    # it survives a checkpoint; a checkpoint without one starts it from the agent's weights
    state = copy.deepcopy(kept.state_dict())
    restored = Learner(kept.cfg, BOUNDS)
    restored.load_state_dict(state)
    assert all(torch.equal(a, b) for a, b in zip(restored.agent_ema.parameters(), kept.agent_ema.parameters()))
    restored.load_state_dict(plain.state_dict())
    assert all(torch.equal(a, b) for a, b in zip(restored.agent_ema.parameters(), plain.agent.parameters()))


def test_evaluating_the_average_of_a_run_that_keeps_none_is_a_clear_error():
    from looking.evaluation.rollouts import acting_net

    learner = Learner(tiny_config(), BOUNDS)
    assert acting_net(learner, "random") == (learner.agent, "random")
    with pytest.raises(ValueError, match="eval-ema-rate"):
        acting_net(learner, "ema")
    kept = Learner(tiny_config(eval_ema_rate=1e-3), BOUNDS)
    assert acting_net(kept, "ema") == (kept.agent_ema, "agent")
    with pytest.raises(ValueError, match="eval_ema_rate"):
        AgentConfig(eval_ema_rate=0.0)


def test_reward_contrast_stretches_each_targets_rewards_about_a_uniform_guess():
    """AgentConfig.reward_contrast: target i's learned rewards become -ln K + c_i (r + ln K),
    clipped to [-reward_bound, 0]; a factor of 1 leaves a target's rewards as they were, and
    the predictor's loss (what evaluation scores) is untouched."""
    cfg = tiny_config(n_step=2)
    stretched = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, reward_contrast=(1.0, 3.0)))
    torch.manual_seed(0)
    plain = Learner(cfg, BOUNDS)
    torch.manual_seed(0)
    scaled = Learner(stretched, BOUNDS)
    batch = filled_replay(cfg).sample(8)
    assert set(batch.target) == {0, 1}  # both targets in the batch
    r, r_scaled = plain.rewards(batch), scaled.rewards(batch)
    centre = -math.log(cfg.predictor.num_atoms)
    expect = (centre + 3.0 * (r - centre)).clamp(-plain.sup.reward_bound, 0.0)
    is_1 = torch.as_tensor(batch.target) == 1
    assert torch.equal(r_scaled[~is_1], r[~is_1])
    torch.testing.assert_close(r_scaled[is_1], expect[is_1])
    assert not torch.allclose(r_scaled[is_1], r[is_1])
    assert _losses_of_one_step(plain, batch)["predictor_loss"] == _losses_of_one_step(scaled, batch)["predictor_loss"]


@pytest.mark.parametrize("contrast", [(1.0,), (1.0, 0.0), (1.0, float("nan")), [1.0, 2.0]])
def test_reward_contrast_needs_one_positive_factor_per_target(contrast):
    with pytest.raises(ValueError, match="reward_contrast"):
        tiny_config(reward_contrast=contrast)


def test_multi_tensor_adam_learns_the_same_bit_for_bit_as_the_per_tensor_loop():
    """The learner's optimizers use Adam's foreach loop for speed (learner.adam); that is a
    change of speed only: the same updates give the same networks as torch's per-tensor loop."""
    fast, slow, batches = _twin_learners(4)
    for owner, name in ((slow, "predictor_opt"), (slow.d4pg, "critic_opt"), (slow.d4pg, "policy_opt")):
        group = getattr(owner, name).param_groups[0]
        setattr(owner, name, torch.optim.Adam(group["params"], lr=group["lr"], foreach=False))
    assert all(g["foreach"] for o in (fast.predictor_opt, fast.d4pg.critic_opt, fast.d4pg.policy_opt) for g in o.param_groups)
    before = _snapshot(fast.agent) + _snapshot(fast.predictor)
    for batch in batches:
        torch.manual_seed(1)
        fast.step(batch)
        torch.manual_seed(1)
        slow.step(batch)
    after = [*fast.agent.parameters(), *fast.predictor.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(before, after))  # it learned something
    for a, b in zip(after, [*slow.agent.parameters(), *slow.predictor.parameters()]):
        assert torch.equal(a, b)
