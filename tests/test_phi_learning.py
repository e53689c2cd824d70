"""The learned-features pipeline (paper Fig. 5B) end to end at a tiny scale, in process."""

import json

import numpy as np

from configs import phi_learning as phi_config
from sfagents import config, feature_learning, library, phi_learning, train


def tiny(dim=3):
    c = phi_config.get_config(f"dim={dim},quick")
    c.num_seeds = 2
    c.actor.num_envs = 2
    c.train.final_eval_episodes = 4
    c.phi_learning.iterations = 30
    c.phi_learning.fill_iterations = 12
    c.phi_learning.sf_episodes = 20
    c.phi_learning.regress_episodes = 2
    c.phi_learning.regress_eval_episodes = 2
    return c


def test_stage_configs_validate_and_follow_the_spec(tmp_path):
    sf, regress = phi_learning.stage_configs(tiny(3), str(tmp_path))
    s = config.validate(sf, tuple(train.AGENTS))
    assert s.agent == "sf" and s.policies == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    assert s.env.episode_length == 40 and s.sf_features.endswith("phi_model")
    r = config.validate(regress, tuple(train.AGENTS))
    assert r.agent == "regress_w" and r.num_envs * r.unroll_length == 10
    assert r.learner.learning_rate == 3e-2 and r.eval_every_episodes == 1


def test_pipeline_runs_and_resumes(tmp_path):
    c = tiny(3)
    results = phi_learning.run(c, str(tmp_path), progress=False)
    model = feature_learning.load_model(str(tmp_path / "phi_model"))
    assert model.dim == 3
    lib = library.load(str(tmp_path / "sf" / "library"))
    assert lib.num_features == 3 and lib.feature.startswith("phi_tilde:")
    np.testing.assert_array_equal(lib.policies, np.eye(3))
    assert np.isfinite(results["regress_w"]["final_eval"]["mean"])
    assert np.isfinite(results["phi_model"]["heldout_w3_mse"]["mean"])
    rows = [
        json.loads(x) for x in (tmp_path / "regress_w" / "metrics.jsonl").read_text().splitlines()
    ]
    assert len(rows) == 2 and "w_hat_2" in rows[-1]
    again = phi_learning.run(c, str(tmp_path), progress=False)  # every stage is done: reused
    assert again["regress_w"] == results["regress_w"]
