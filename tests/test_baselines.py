"""The Table 1 methods: their configs are the paper's, finished jobs clean up, the Oracle's sweep splits over processes."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from looking.evaluation.baselines import predictor_episodes, predictor_updates
from looking.evaluation.methods import method_config, method_of
from looking.presets import PRESETS


def test_baseline_configs_are_the_papers():
    base = PRESETS["smoke"]
    random = method_config("random", base, "conventional", 3)
    assert random.agent.policy_lr == 0 and random.agent.critic_lr == 0 and random.env.camera.kind == "conventional" and random.seed == 3
    geometric = method_config("geometric", base, "foveal", 0)
    assert geometric.env.yaw_control == "look_at_hand" and geometric.agent.policy_lr == 0
    assert [method_of(c) for c in (random, geometric, method_config("ours", base, "foveal", 0))] == ["random", "geometric", "ours"]
    assert predictor_updates(base) == int(
        base.replay.samples_per_insert * (base.total_env_steps - base.replay.min_size) / base.replay.batch_size
    )
    assert predictor_updates(dataclasses.replace(base, still_row_updates=7)) == 7  # a preset's shorter fit of its still rows
    with pytest.raises(ValueError, match="still_row_updates=-1 is out of range"):
        dataclasses.replace(base, still_row_updates=-1)
    assert predictor_episodes(base) == base.total_env_steps // base.env.steps_per_episode  # as much as the run acts
    with pytest.raises(ValueError, match="not a training run"):
        method_config("oracle", base, "foveal", 0)


def test_a_finished_blind_job_removes_its_checkpoints(tmp_path):
    """The checkpoints of a predictor-only job hold its episodes (about a GB at a preset's
    budget): once the job's result is written they are removed."""
    from looking.evaluation.baselines import run_baseline

    out = tmp_path / "blind"
    cfg = dataclasses.replace(PRESETS["smoke"], total_env_steps=120)
    path = run_baseline("blind", cfg, "conventional", 0, out, episodes_per_target=1, progress=False)
    assert path.is_file() and not (out / "partial").exists()


def test_an_oracle_sweep_splits_over_processes(tmp_path, monkeypatch, capsys):
    """--poses computes a share of the sweep; the share that completes it writes the result,
    from every pose's file, and no pose is computed twice."""
    from looking.cli import main
    from looking.evaluation import baselines

    computed = []

    def fake_pose(cfg, episodes_per_target, seed, progress, desc="", state_dir=None):
        k = len(computed)
        computed.append(cfg.env.camera_pose)
        end_l = {"a": 3.0 - k, "b": 1.0 + k}  # pose 2 is best for a, pose 0 for b
        return {
            "per_target": {s: {"end_L": [v]} for s, v in end_l.items()},
            "summary": {s: {"end_L": v} for s, v in end_l.items()},
            "env_steps": 10,
            "updates": 2,
        }

    monkeypatch.setattr(baselines, "evaluate_fixed_pose", fake_pose)
    poses = baselines.ORACLE_POSES[:3]
    out = tmp_path / "oracle"
    base = PRESETS["smoke"]
    assert baselines.run_baseline("oracle", base, "foveal", 0, out, 1, progress=False, poses=poses, pose_indices=(0, 1)) is None
    assert sorted(p.name for p in (out / "poses").iterdir()) == ["0.json", "1.json"] and not (out / "eval").exists()
    path = baselines.run_baseline("oracle", base, "foveal", 0, out, 1, progress=False, poses=poses, pose_indices=(2,))
    result = json.loads(path.read_text())
    assert len(computed) == 3 and result["env_steps"] == 30
    assert {s: b["pose_index"] for s, b in result["best_pose"].items()} == {"a": 2, "b": 0}
    # a share run with other settings (here: 2 episodes per target) is refused, not mixed in
    (out / "eval" / "agent.json").unlink()
    odd = json.loads((out / "poses" / "1.json").read_text())
    odd["per_target"]["a"]["end_L"] *= 2
    (out / "poses" / "1.json").write_text(json.dumps(odd))
    with pytest.raises(ValueError, match="disagree on budget, targets or episodes"):
        baselines.run_baseline("oracle", base, "foveal", 0, out, 1, progress=False, poses=poses, pose_indices=(2,))
    with pytest.raises(ValueError, match="pose indices \\[7\\] are out of range"):
        baselines.run_baseline("oracle", base, "foveal", 0, tmp_path / "o2", 1, progress=False, poses=poses, pose_indices=(7,))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["baseline", "blind", "--poses", "1", "--out", str(tmp_path / "b")])
    assert exc.value.code == 2 and "--poses is the oracle's" in capsys.readouterr().err
    # the CLI says what is left
    monkeypatch.setattr(baselines, "ORACLE_POSES", poses)
    main(["baseline", "oracle", "--poses", "1", "--out", str(tmp_path / "o3"), "--no-progress"])
    assert json.loads(capsys.readouterr().out) == {"out": str(tmp_path / "o3"), "method": "oracle", "poses_done": [1], "poses_left": [0, 2]}


def test_the_agents_end_view_is_the_medoid_episodes_pose_and_needs_end_poses():
    """Per target, the pose of the episode whose end position is nearest all the others: with
    two ends at one corner and one far away, a corner's pose (a per-joint mean would fall in
    between, a pose the agent never took). An evaluation without end poses gets a clear error."""
    from looking.evaluation import baselines

    corner, far = [3.1, 0.0, 0.2, 0.1], [0.0, 1.2, 0.6, -0.2]
    ours = {
        "per_target": {
            "a": {"end_camera_pos": [[1.0, 0.0, 0.0], [0.0, 0.0, 2.0], [1.0, 0.0, 0.01]], "end_pose": [corner, far, corner]},
            "b": {"end_camera_pos": [[0.0, 0.0, 2.0]], "end_pose": [far]},
        }
    }
    assert baselines.agent_end_poses(ours) == {"a": tuple(corner), "b": tuple(far)}
    assert baselines.agent_end_poses(ours, targets=("b",)) == {"b": tuple(far)}
    # An end at the range's corner, recorded to 6 decimals (azimuth 3.141593 > pi): clipped
    # back into the range, a still pose that EnvConfig accepts.
    from looking.config import EnvConfig

    ours["per_target"]["b"]["end_pose"] = [[3.141593, 0.0, 0.2, -3.141593]]
    pose = baselines.agent_end_poses(ours, targets=("b",))["b"]
    assert pose == (math.pi, 0.0, 0.2, -math.pi) and EnvConfig(camera_pose=pose).camera_pose == pose
    del ours["per_target"]["a"]["end_pose"]
    with pytest.raises(ValueError, match="has no end_pose"):
        baselines.agent_end_poses(ours)


def test_the_oracle_takes_an_agent_view_as_a_pose_when_it_is_best(tmp_path, monkeypatch):
    """The still job with agent views: each is a row of the one-hand collection; two targets
    ending at one pose share one fit (two files); the Oracle's per-target choice spans the
    sweep and the agent views, and its result keeps each view's episodes beside the sweep's best."""
    from looking.evaluation import baselines, still_rows

    poses = baselines.ORACLE_POSES[:2]
    view = (3.1, 0.0, 0.2, 0.0)
    fitted: list[list[str]] = []

    def fake_train(base, rows, episodes, updates, seed, state_dir, progress):
        fitted.append([r.name for r in rows])
        return {r.name: r for r in rows}

    def fake_result(cfg, learner, episodes_per_target, seed):
        # a is read best from the agent view, b from sweep pose 1
        end = {"a": 1.0 if learner.name.startswith("agent") else 2.0 + (learner.name == "pose-1"), "b": 1.5 - 0.5 * (learner.name == "pose-1")}
        return {
            "per_target": {s: {"end_L": [v, v + 0.1], "hand_digest": [7.0, 8.0]} for s, v in end.items()},
            "summary": {s: {"end_L": v + 0.05} for s, v in end.items()},
            "env_steps": 10,
            "updates": 2,
            "pose": list(cfg.env.camera_pose),
        }

    monkeypatch.setattr(still_rows, "train_still_rows", fake_train)
    monkeypatch.setattr(baselines, "_fixed_pose_result", fake_result)
    blind, oracle = tmp_path / "blind", tmp_path / "oracle"
    baselines.run_still_rows(PRESETS["smoke"], "foveal", 0, blind, oracle, 2, False, poses, agent_poses={"a": view, "b": view})
    assert fitted == [["blind", "pose-0", "pose-1", "agent-a"]]  # one fit for the view both targets share
    assert sorted(p.name for p in (oracle / "poses").iterdir()) == ["0.json", "1.json", "agent-a.json", "agent-b.json"]
    result = json.loads((oracle / "eval" / "agent.json").read_text())
    assert result["best_pose"]["a"] == {"pose_index": "agent-a", "pose": list(view)}
    assert result["best_pose"]["b"]["pose_index"] == 1
    assert result["per_target"]["a"]["end_L"] == [1.0, 1.1] and result["env_steps"] == 30  # the shared fit counted once
    a = result["agent_views"]["a"]
    assert a["end_L"] == [1.0, 1.1] and a["sweep_best"] == {"pose_index": 0, "end_L": [2.0, 2.1], "hand_digest": [7.0, 8.0]}
