"""Every invalid config value gives a clear error naming its field; configs round-trip."""

from __future__ import annotations

import json

import pytest

from looking.config import AgentConfig, PredictorConfig, ReplayConfig, RunConfig, config_to_dict, run_config_from_dict
from looking.presets import PRESETS


@pytest.mark.parametrize(
    "factory,field",
    [
        (lambda: AgentConfig(gamma=1.5), "gamma"),
        (lambda: AgentConfig(n_step=0), "n_step"),
        (lambda: AgentConfig(sigma=-1.0), "sigma"),
        (lambda: AgentConfig(epsilon=1.5), "epsilon"),
        (lambda: AgentConfig(sigma_final=-0.1, sigma_anneal_until_updates=10), "sigma_final"),
        (lambda: AgentConfig(sigma_final=0.1, sigma_anneal_from_updates=10, sigma_anneal_until_updates=10), "sigma_anneal_until_updates"),
        (lambda: AgentConfig(sigma_anneal_from_updates=-1), "sigma_anneal_from_updates"),
        (lambda: AgentConfig(v_min=1.0), "v_min"),
        (lambda: AgentConfig(target_tau=0.0), "target_tau"),
        (lambda: PredictorConfig(num_atoms=1), "num_atoms"),
        (lambda: PredictorConfig(half_life_s=0.0), "half_life_s"),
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


def test_a_saved_config_with_a_retired_field_loads_at_its_neutral_value_and_is_refused_at_another():
    """Run directories written before a field was retired still load when the field held the
    value that changed nothing; any other value was another method, refused with its name."""
    from looking.config import RETIRED_FIELDS
    from looking.errors import ConfigError

    data = config_to_dict(PRESETS["cpu-demo"])
    for section, key in (("agent", "noise_correlation"), ("predictor", "extra_updates"), ("env", "cambot_deadband")):
        data[section][key] = RETIRED_FIELDS[{"agent": "AgentConfig", "predictor": "PredictorConfig", "env": "EnvConfig"}[section]][key][0]
    data["acting"] = "thread"
    assert run_config_from_dict(data) == PRESETS["cpu-demo"]
    data["agent"]["noise_correlation"] = 0.5
    with pytest.raises(ConfigError, match="noise_correlation=0.5: this setting was retired"):
        run_config_from_dict(data)


def test_config_errors_are_user_errors_and_value_errors():
    """A bad value is the user's to fix (one line, exit 2 at the command line), and stays a
    ValueError for code that catches those."""
    from looking.errors import ConfigError, UserError

    with pytest.raises(ConfigError) as info:
        ReplayConfig(capacity=10)
    assert isinstance(info.value, UserError) and isinstance(info.value, ValueError)
