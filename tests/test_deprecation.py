"""Renamed public names keep working for one release, with a DeprecationWarning naming the new one."""

import pytest

import bellmanrl.tabular as tabular
from bellmanrl.deprecation import renamed, renamed_attributes
from bellmanrl.maintenance import compare as maintenance_compare
from bellmanrl.tabular import bandits


def test_renamed_function_calls_the_new_one_and_warns():
    def new(x, *, y=1):
        return x + y

    old = renamed(new, "pkg.old")
    with pytest.warns(DeprecationWarning, match=r"^pkg\.old is now .*new; the old name will stop working"):
        assert old(2, y=3) == 5
    assert old.__name__ == "old"


def test_renamed_attributes_serve_the_new_value_and_refuse_unknown_names():
    namespace = {"NEW": [1, 2]}
    getattr_ = renamed_attributes({"OLD": "NEW"}, namespace, "pkg")
    with pytest.warns(DeprecationWarning, match=r"^pkg\.OLD is now pkg\.NEW"):
        assert getattr_("OLD") is namespace["NEW"]
    with pytest.raises(AttributeError, match="has no attribute 'MISSING'"):
        getattr_("MISSING")


def test_tabular_registry_old_names():
    with pytest.warns(DeprecationWarning, match="ALGORITHM_SPECS"):
        from bellmanrl.tabular import ALGORITHMS
    assert ALGORITHMS is tabular.ALGORITHM_SPECS
    with pytest.warns(DeprecationWarning, match="algorithm_spec"):
        from bellmanrl.tabular.registry import get_algorithm
    assert get_algorithm("Q_Learning") is tabular.algorithm_spec("q-learning")


def test_compare_functions_old_names():
    assert maintenance_compare.compare.__wrapped__ is maintenance_compare.compare_policies
    with pytest.warns(DeprecationWarning, match="compare_bandits"):
        old = bandits.compare(["greedy"], runs=3, steps=5, seed=0)
    new = bandits.compare_bandits(["greedy"], runs=3, steps=5, seed=0)
    assert (old[0].average_reward == new[0].average_reward).all()
