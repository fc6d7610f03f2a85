"""The maintenance tour section (quick budgets) and the deep-policy adapters of the comparison."""

import numpy as np

from bellmanrl.maintenance.config import load_config
from bellmanrl.maintenance.dynamics import MaintenanceSystem
from bellmanrl.maintenance.learners import deep_controller, deep_table
from bellmanrl.maintenance.model import build_model
from bellmanrl.tour import SECTIONS, TourContext


def test_tour_section_quick(tmp_path):
    from bellmanrl.tour.maintenance import section

    assert "bellmanrl.tour.maintenance:section" in SECTIONS
    sec = section(TourContext(run_dir=tmp_path, seed=0, quick=True))
    for name in ("corrective", "preventive-best", "random", "optimal", "q-learning", "q-learning-ucb", "sarsa"):
        assert f"\n{name} " in sec.text
    assert "100.0%" in sec.text
    assert sec.figures and sec.figures[0].stat().st_size > 10_000


def test_deep_policy_adapters_read_the_vector_observation():
    model = build_model(load_config())

    def act(obs, deterministic):  # "maintain c2 (action 2) once its age (column 5) reaches 3"
        obs = np.asarray(obs)
        assert obs.dtype == np.float32 and obs.ndim == 2 and obs.shape[1] == 8 and deterministic
        return np.where((obs[:, 5] >= 3) & (obs[:, 0] == 0), 2, 0)

    table = deep_table(model, act)
    assert table.shape == (model.mdp.n_states,)
    assert table[model.state_of((0, 0, 0, 0, 1, 3, 0, 0))] == 2 and table[0] == 0
    system = MaintenanceSystem(load_config())
    system.reset(np.random.default_rng(0))
    system.age[0] = [1, 4]
    assert deep_controller(act)([system.observation(0)], system, None) == [2]
