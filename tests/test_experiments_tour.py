"""The experiments section of the tour: a tiny study and comparison, figures on disk."""

import re

from bellmanrl.tour.experiments import section
from bellmanrl.tour import SECTIONS, TourContext


def test_experiments_section_quick(tmp_path):
    assert "bellmanrl.tour.experiments:section" in SECTIONS
    sec = section(TourContext(run_dir=tmp_path, seed=0, quick=True))
    assert sec.figures and all(p.is_file() and p.stat().st_size > 0 for p in sec.figures)
    assert {p.name for p in sec.figures} == {"history.png", "importance.png", "curves.png", "comparison.png"}
    best = float(re.search(r"best trial \d+: ([0-9.]+)", sec.text).group(1))
    assert 0.0 <= best <= 14 / 17 + 1e-9  # a success probability, at most FrozenLake's optimum
    assert "t-based 95% interval" in sec.text and "q-learning (tuned)" in sec.text
