"""The tour's tabular section: value iteration, SARSA and Q-learning side by side on FrozenLake."""

import re

from bellmanrl.tour.tabular import section
from bellmanrl.tour import SECTIONS, TourContext


def test_tabular_section_quick(tmp_path):
    assert "bellmanrl.tour.tabular:section" in SECTIONS
    sec = section(TourContext(run_dir=tmp_path, seed=0, quick=True))
    lines = sec.text.splitlines()
    vi = next(ln for ln in lines if ln.startswith("value iteration "))
    assert "0.5420" in vi  # V*(start) of slippery 4x4 under gamma 0.99
    for name in ("sarsa", "q-learning"):
        row = next(ln for ln in lines if ln.startswith(name + " "))
        start, greedy = (float(x) for x in re.findall(r"-?\d+\.\d+", row)[:2])
        assert 0.0 <= greedy <= 0.5420 + 1e-4  # no learned policy beats the optimum
    assert len(sec.figures) == 2 and all(f.stat().st_size > 10_000 for f in sec.figures)
