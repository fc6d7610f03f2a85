"""95% intervals against hand computations, and compare's table built from them."""

import numpy as np
import pytest

from bellmanrl.errors import ConfigError
from bellmanrl.experiments.backends import Backend
from bellmanrl.experiments.compare import Entry, compare, format_table
from bellmanrl.experiments.objectives import ObjectiveSpec
from bellmanrl.stats import bootstrap_interval, interval, t_interval

# t_{4, 0.975} from a printed table (e.g. NIST/SEMATECH e-Handbook, table 1.3.6.7.2): 2.776
T4 = 2.7764451051977987


def test_t_interval_by_hand():
    iv = t_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    # mean 3, s = sqrt(2.5), sem = s / sqrt(5) = sqrt(0.5)
    half = T4 * np.sqrt(0.5)
    assert iv.mean == pytest.approx(3.0)
    assert iv.low == pytest.approx(3.0 - half, rel=1e-12)
    assert iv.high == pytest.approx(3.0 + half, rel=1e-12)
    assert iv.half_width == pytest.approx(1.9632432, abs=1e-6)
    assert iv.method == "t" and iv.describe() == "t-based 95%"


def test_t_interval_one_value_is_unbounded_and_bad_input_is_named():
    iv = t_interval([0.7])
    assert iv.mean == 0.7 and iv.low == -np.inf and iv.high == np.inf
    with pytest.raises(ConfigError, match="finite"):
        t_interval([1.0, np.nan])
    with pytest.raises(ConfigError, match="at least one"):
        t_interval([])
    with pytest.raises(ConfigError, match="unknown interval method"):
        interval([1.0, 2.0], method="wald")


def test_bootstrap_two_values_by_hand():
    # Resample means of {0, 1} (n = 2) take 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4:
    # the 2.5% quantile is 0 and the 97.5% quantile is 1.
    iv = bootstrap_interval([0.0, 1.0], np.random.default_rng(0), n_resamples=20_000)
    assert (iv.low, iv.high, iv.mean) == (0.0, 1.0, 0.5)
    assert iv.describe() == "percentile bootstrap 95%"


def test_bootstrap_is_seeded_and_close_to_t_for_many_values():
    x = np.random.default_rng(1).normal(10.0, 2.0, size=200)
    a = bootstrap_interval(x, np.random.default_rng(5))
    b = bootstrap_interval(x, np.random.default_rng(5))
    assert (a.low, a.high) == (b.low, b.high)
    t = t_interval(x)
    assert a.low == pytest.approx(t.low, abs=0.1) and a.high == pytest.approx(t.high, abs=0.1)


def per_seed_value(params, seed, spec):
    """A custom objective whose seed values are known: offset + seed**2, with a short curve."""
    return params["offset"] + float(seed) ** 2, [float(seed), float(seed) + 1.0]


def test_compare_rows_match_hand_computed_intervals(tmp_path):
    spec = ObjectiveSpec(per_seed_value, "FrozenLake-v1", seeds=4, base_seed=0)
    entries = [Entry("low", spec.algo_name, {"offset": 0.0}), Entry("high", spec.algo_name, {"offset": 10.0})]
    entries = [Entry(e.label, per_seed_value, e.params) for e in entries]
    out = compare(entries, spec, ci="t", backend=Backend("local", 1), run_dir=tmp_path)
    # seeds 0..3 -> values 0, 1, 4, 9: mean 3.5, s^2 = (12.25 + 6.25 + 0.25 + 30.25) / 3 = 49/3
    t3 = 3.182446305284263  # t_{3, 0.975}
    half = t3 * np.sqrt(49.0 / 3.0) / 2.0
    low, high = out.rows
    assert low["algo"] == "low" and low["values"] == [0.0, 1.0, 4.0, 9.0] and low["seeds"] == 4
    assert low["mean"] == pytest.approx(3.5)
    assert low["ci95"] == pytest.approx([3.5 - half, 3.5 + half], rel=1e-12)
    assert high["mean"] == pytest.approx(13.5) and high["ci95"] == pytest.approx([13.5 - half, 13.5 + half])
    assert out.interval == "t-based 95%"
    assert "t-based 95% interval" in out.summary
    for name in ("seeds.csv", "curves.csv", "curves.png", "comparison.png", "summary.txt", "settings.json"):
        assert (tmp_path / name).is_file(), name
    assert (tmp_path / "seeds.csv").read_text().count("\n") == 1 + 8  # header + algorithms x seeds
    table = format_table(out.rows, out.interval)
    assert f"[{3.5 - half:.4g}, {3.5 + half:.4g}]" in table


def test_compare_keeps_going_when_a_seed_fails(tmp_path):
    def flaky(params, seed, spec):
        if seed == 1:
            raise RuntimeError("boom on seed 1")
        return float(seed)

    spec = ObjectiveSpec(flaky, "FrozenLake-v1", seeds=3)
    out = compare([Entry("flaky", flaky)], spec, run_dir=tmp_path, ci="bootstrap")
    (row,) = out.rows
    assert row["values"] == [0.0, 2.0] and row["seed_ids"] == [0, 2] and row["failed"] == 1
    assert "boom on seed 1" in row["errors"][0]
    assert out.interval == "percentile bootstrap 95%"


def test_params_file_labels_one_algorithm_twice(tmp_path):
    from bellmanrl.experiments.compare import read_entries

    path = tmp_path / "params.toml"
    path.write_text(f'[tuned]\nalgo = "{__name__}:per_seed_value"\noffset = 100.0\n\n'
                    f'["{__name__}:per_seed_value"]\noffset = 0.5\n')
    entries = read_entries(["tuned", f"{__name__}:per_seed_value"], path)
    assert [(e.label, e.algo, dict(e.params)) for e in entries] == [
        ("tuned", f"{__name__}:per_seed_value", {"offset": 100.0}),
        (f"{__name__}:per_seed_value", f"{__name__}:per_seed_value", {"offset": 0.5}),
    ]
    spec = ObjectiveSpec(entries[0].algo, "FrozenLake-v1", seeds=2)
    out = compare(entries, spec, run_dir=tmp_path / "run")
    assert [r["values"] for r in out.rows] == [[100.0, 101.0], [0.5, 1.5]]
    with pytest.raises(ConfigError, match="listed twice"):
        read_entries(["tuned", "tuned"], path)
