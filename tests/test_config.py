"""Every invalid config value gives a clear error naming its field; configs round-trip."""

from __future__ import annotations

import json

import pytest

from looking.config import PRESETS, AgentConfig, PredictorConfig, ReplayConfig, RunConfig, config_to_dict, run_config_from_dict


@pytest.mark.parametrize(
    "factory,field",
    [
        (lambda: AgentConfig(gamma=1.5), "gamma"),
        (lambda: AgentConfig(n_step=0), "n_step"),
        (lambda: AgentConfig(sigma=-1.0), "sigma"),
        (lambda: AgentConfig(noise_correlation=1.0), "noise_correlation"),
        (lambda: AgentConfig(v_min=1.0), "v_min"),
        (lambda: AgentConfig(target_tau=0.0), "target_tau"),
        (lambda: PredictorConfig(num_atoms=1), "num_atoms"),
        (lambda: PredictorConfig(half_life_s=0.0), "half_life_s"),
        (lambda: PredictorConfig(torso_blocks=-1), "torso_blocks"),
        (lambda: AgentConfig(torso_blocks=True), "torso_blocks"),
        (lambda: ReplayConfig(capacity=10), "capacity"),
        (lambda: ReplayConfig(batch_size=0), "batch_size"),
        (lambda: ReplayConfig(capacity=1000, min_size=2000), "min_size"),
        (lambda: RunConfig(total_env_steps=0), "total_env_steps"),
        (lambda: RunConfig(device="tpu"), "device"),
    ],
)
def test_invalid_values_name_their_field(factory, field):
    with pytest.raises(ValueError, match=field):
        factory()


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_round_trip_through_json(name):
    cfg = PRESETS[name]
    assert run_config_from_dict(json.loads(json.dumps(config_to_dict(cfg)))) == cfg


def test_unknown_field_in_saved_config_is_a_clear_error():
    data = config_to_dict(PRESETS["smoke"])
    data["agent"]["learning_speed"] = 3
    with pytest.raises(ValueError, match="learning_speed"):
        run_config_from_dict(data)


def test_gamma_pred_from_half_life():
    assert PredictorConfig().gamma_pred(0.2) == pytest.approx(0.25)
    assert PredictorConfig(half_life_s=0.2).gamma_pred(0.2) == pytest.approx(0.5)


def test_cpu_paper_budget_has_margin_over_every_committed_seed():
    """`cpu-paper`'s budget rests on committed scans (docs/results-cpu-paper.md): every seed
    run with the preset's method (target relabelling, the curriculum) first passes both
    wrists at a milestone, and the budget is at least 1.2x the slowest of them. Lowering
    the budget below that evidence, or losing the scans, fails here."""
    from pathlib import Path

    results = Path(__file__).resolve().parents[1] / "docs" / "results" / "cpu-paper"
    scans = [results / f"{name}-time_to_effect.json" for name in ("relabel-seed2", "relabel-seed3", "fresh-seed4", "fresh-seed5")]
    scans.append(results / "margin-seed6" / "time_to_effect.json")
    first = []
    for path in scans:
        scan = json.loads(path.read_text())
        assert scan["targets"] == ["wrist_flexion", "wrist_deviation"], path
        assert scan["first_passing"] is not None, path
        first.append(scan["first_passing"]["env_steps"])
    budget = PRESETS["cpu-paper"].total_env_steps
    assert budget >= 1.2 * max(first) - 100, (budget, first)  # milestones land a few steps past the round number
    # the registered seed 6 passes at every milestone it was scanned at, up to the budget itself
    seed6 = json.loads((results / "margin-seed6" / "time_to_effect.json").read_text())
    assert seed6["passes_at_end"] and max(p["env_steps"] for p in seed6["points"]) >= budget
