"""The tabular algorithm table is gathered from the algorithm files themselves."""

import pytest

from bellmanrl.errors import UnknownAlgorithmError
from bellmanrl.tabular import ALGORITHMS, get_algorithm
from bellmanrl.tabular import kernels
from bellmanrl.tabular.registry import MODULES


def test_every_algorithm_comes_from_the_specs_of_its_own_file():
    from_files = [spec for module in MODULES for spec in module.SPECS]
    assert [s.name for s in from_files] == list(ALGORITHMS)
    assert len(set(ALGORITHMS)) == len(from_files) == 19
    for module in MODULES:
        for spec in module.SPECS:
            assert spec.episode.__module__ == module.__name__  # the generic episode lives in the same file
            assert ALGORITHMS[spec.name] is spec


def test_aliases_resolve_to_their_algorithm_and_shadow_no_name():
    aliases = {alias: spec.name for spec in ALGORITHMS.values() for alias in spec.aliases}
    assert not set(aliases) & set(ALGORITHMS)
    assert len(aliases) == sum(len(s.aliases) for s in ALGORITHMS.values())  # no alias names two algorithms
    for alias, name in aliases.items():
        assert get_algorithm(alias.upper().replace("-", "_")).name == name
    assert get_algorithm("dyna-q+").name == "dyna-q-plus"
    with pytest.raises(UnknownAlgorithmError, match="did you mean q-learning"):
        get_algorithm("q-learnin")


def test_every_compiled_algorithm_has_a_seed_loop_of_its_own():
    codes = [spec.code for spec in ALGORITHMS.values() if spec.fast]
    assert len(set(codes)) == len(codes)  # one kernel code per name
    loops = [kernels._SEED_LOOPS[c] for c in codes]
    assert len({id(f) for f in loops}) == len(loops)
