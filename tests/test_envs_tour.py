"""The envs tour section runs quickly, writes its figures and reports true facts."""

from bellmanrl.tour.envs import section
from bellmanrl.tour import SECTIONS, TourContext


def test_tour_section(tmp_path):
    sec = section(TourContext(run_dir=tmp_path, seed=0, quick=True))
    assert "bellmanrl.tour.envs:section" in SECTIONS
    assert "pi_2  = [0.32 0.12 0.56]" in sec.text
    assert "FrozenLake-v1 (4x4, 8x8, slippery or not): True" in sec.text
    assert [f.name for f in sec.figures] == ["chain_weather.png", "frozenlake_8x8.png"]
    assert all(f.stat().st_size > 5000 for f in sec.figures)
