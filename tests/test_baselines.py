"""The Table 1 methods: their configs are the paper's, finished jobs clean up, the Oracle's sweep splits over processes."""

from __future__ import annotations

import dataclasses
import json

import pytest

from looking.evaluation.baselines import predictor_updates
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
