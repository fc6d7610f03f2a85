"""Search spaces from TOML: shapes, conditions, errors, and the per-algorithm defaults."""

import optuna
import pytest

from bellmanrl.errors import ConfigError
from bellmanrl.experiments.spaces import default_space, load_space, space_from_dict

SPACE = """
episodes = 500
gamma = [0.9, 0.999]
n = [1, 8]
schedule = ["linear", "exponential"]

[alpha]
low = 0.01
high = 1.0
log = true

[exploration]
choices = ["epsilon-greedy", "boltzmann"]

[temperature]
low = 0.05
high = 5.0
when = { exploration = "boltzmann" }
"""


def test_toml_shapes(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text(SPACE)
    space = load_space(path)
    kinds = {p.name: p.kind for p in space.params}
    assert kinds == {"episodes": "fixed", "gamma": "float", "n": "int", "schedule": "categorical",
                     "alpha": "float", "exploration": "categorical", "temperature": "float"}
    assert space.names[0] == "episodes" and space.fixed() == {"episodes": 500}
    alpha = space.params[4]
    assert alpha.log and (alpha.low, alpha.high) == (0.01, 1.0)
    # round trip through the dict the run folder writes
    again = space_from_dict(space.to_dict())
    assert again.to_dict() == space.to_dict()


def test_conditional_parameter_only_when_its_condition_holds(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text(SPACE)
    space = load_space(path)
    base = {"gamma": 0.95, "n": 3, "schedule": "linear", "alpha": 0.1}
    greedy = space.suggest(optuna.trial.FixedTrial({**base, "exploration": "epsilon-greedy"}))
    assert "temperature" not in greedy and greedy["episodes"] == 500 and greedy["n"] == 3
    boltz = space.suggest(optuna.trial.FixedTrial({**base, "exploration": "boltzmann", "temperature": 2.0}))
    assert boltz["temperature"] == 2.0


@pytest.mark.parametrize(
    "text, message",
    [
        ("[alpha]\nlow = 1.0\nhigh = 0.1\n", "low <= high"),
        ("[alpha]\nlow = 0.0\nhigh = 1.0\nlog = true\n", "log = true needs low > 0"),
        ("[alpha]\nlow = 0.1\n", "give low and high"),
        ("[alpha]\nlow = 0.1\nhigh = 0.2\nspread = 3\n", "unknown key"),
        ("[t]\nlow = 1.0\nhigh = 2.0\nwhen = { mode = \"x\" }\n", "must be defined above it"),
        ("x = []\n", "empty list"),
        ("[alpha\n", "not valid TOML"),
    ],
)
def test_bad_spaces_name_file_and_parameter(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_space(path)
    assert "bad.toml" in str(info.value)


def test_default_space_follows_the_config_fields():
    fields = ["episodes", "alpha", "gamma", "epsilon", "exploration", "temperature", "seed"]
    space = default_space("q-learning", fields)
    assert space.names == ["alpha", "gamma", "exploration", "epsilon", "temperature"]
    eps = next(p for p in space.params if p.name == "epsilon")
    assert eps.when == (("exploration", ("epsilon-greedy",)),)
    # without an exploration choice, epsilon always applies
    plain = default_space("sarsa", ["alpha", "epsilon"])
    assert plain.names == ["alpha", "epsilon"] and plain.params[1].when == ()
    with pytest.raises(ConfigError, match="no default search space"):
        default_space("mystery", ["seed"])
