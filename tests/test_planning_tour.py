"""The planning tour section computes the lecture's numbers and writes its figures."""

from bellmanrl.tour.planning import section
from bellmanrl.tour import TourContext


def test_planning_tour_section(tmp_path):
    sec = section(TourContext(run_dir=tmp_path, seed=0, quick=True))
    assert "v_1(14) = 0.3333" in sec.text and "v_2(14) = 0.4444" in sec.text and "v_2(13) = 0.1111" in sec.text
    assert "same policy: True" in sec.text and "converged=True" in sec.text
    assert len(sec.figures) == 2 and all(p.exists() and p.stat().st_size > 5000 for p in sec.figures)
