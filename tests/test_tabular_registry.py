"""The tabular algorithm table is gathered from the algorithm files themselves."""

import pytest

from bellmanrl.errors import UnknownAlgorithmError
from bellmanrl.tabular import ALGORITHM_SPECS, algorithm_spec
from bellmanrl.tabular import kernels
from bellmanrl.tabular.registry import MODULES


def test_every_algorithm_comes_from_the_specs_of_its_own_file():
    from_files = [spec for module in MODULES for spec in module.SPECS]
    assert [s.name for s in from_files] == list(ALGORITHM_SPECS)
    assert len(set(ALGORITHM_SPECS)) == len(from_files) == 19
    for module in MODULES:
        for spec in module.SPECS:
            assert spec.episode.__module__ == module.__name__  # the generic episode lives in the same file
            assert ALGORITHM_SPECS[spec.name] is spec


def test_aliases_resolve_to_their_algorithm_and_shadow_no_name():
    aliases = {alias: spec.name for spec in ALGORITHM_SPECS.values() for alias in spec.aliases}
    assert not set(aliases) & set(ALGORITHM_SPECS)
    assert len(aliases) == sum(len(s.aliases) for s in ALGORITHM_SPECS.values())  # no alias names two algorithms
    for alias, name in aliases.items():
        assert algorithm_spec(alias.upper().replace("-", "_")).name == name
    assert algorithm_spec("dyna-q+").name == "dyna-q-plus"
    with pytest.raises(UnknownAlgorithmError, match="did you mean q-learning"):
        algorithm_spec("q-learnin")


def test_every_compiled_algorithm_has_a_seed_loop_of_its_own():
    codes = [spec.code for spec in ALGORITHM_SPECS.values() if spec.fast]
    assert len(set(codes)) == len(codes)  # one kernel code per name
    loops = [kernels._SEED_LOOPS[c] for c in codes]
    assert len({id(f) for f in loops}) == len(loops)
