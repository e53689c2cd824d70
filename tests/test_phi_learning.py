"""The learned-features pipeline (paper Fig. 5B) end to end at a tiny scale, in process."""

import copy
import json

import jax
import numpy as np
import pytest
from compiles import Compiles

from sfagents import config, feature_learning, library, parallel, phi_learning
from sfagents.configs import phi_learning as phi_config
from sfagents.envs.scavenger import Scavenger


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
    s = config.validate(sf)
    assert s.agent == "sf" and s.options.policies == (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )
    assert s.env.episode_length == 40 and s.options.features.endswith("phi_model")
    r = config.validate(regress)
    assert r.agent == "regress_w" and r.num_envs * r.unroll_length == 10
    assert r.learner.learning_rate == 3e-2 and r.eval_every_episodes == 1


def test_features_sharded_over_two_devices_equal_one_device(tmp_path):
    """Stage 1 shards its seeds over the devices like a training run; the features and
    their held-out error are the same as on one device (float32 rounding aside). The
    regression and its held-out error compile side by side and are then called without
    compiling again (arguments of the shapes and shardings they compiled for)."""
    out = {}
    for devices in (1, 2):
        c = tiny(2)
        c.num_devices = devices
        c.phi_learning.iterations, c.phi_learning.fill_iterations = 30, 25  # trains from ~20
        with Compiles() as compiles:
            info = phi_learning.train_features(c, str(tmp_path / str(devices)))
        assert compiles.names.count("jit(<lambda>)") == 1, compiles.names  # the regression
        assert compiles.names.count("jit(heldout_error)") == 1, compiles.names
        model = feature_learning.load_model(str(tmp_path / str(devices) / "phi_model"), Scavenger())
        out[devices] = (info, model.params)
    (info_1, params_1), (info_2, params_2) = out[1], out[2]
    # Another device count sums the minibatch (128 examples) in another order: a float32
    # sum of n terms moves by at most n * eps = 128 * 6e-8 ~ 8e-6 of its absolute sum, so
    # a gradient by ~1e-5 relative, and Adam's step by as much: rtol 1e-5, atol 1e-6 near 0.
    # Where a gradient is itself near 0 its sign can flip, and Adam's normalised step (up
    # to lr = 3e-3) then differs: few entries, so all but 0.1% must keep the first bound,
    # and every entry must stay within 1e-4 (a few such steps' worth of lr * 1e-2).
    for a, b in zip(jax.tree.leaves(params_1), jax.tree.leaves(params_2), strict=True):
        a, b = np.asarray(a), np.asarray(b)
        outside = np.abs(a - b) > 1e-5 * np.abs(b) + 1e-6
        assert outside.mean() <= 1e-3, (outside.sum(), outside.size)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-4)
    kernel = max(jax.tree.leaves(params_1), key=np.size)
    assert not np.allclose(kernel[0], kernel[1])  # the seeds are different networks
    assert np.isfinite(info_1["final_train_loss"]["mean"])  # it trained
    for key in ("final_train_loss", "heldout_mse"):
        np.testing.assert_allclose(info_1[key]["mean"], info_2[key]["mean"], rtol=1e-4)


def test_a_job_given_a_trained_model_uses_it_and_the_pipeline_resumes(tmp_path):
    """`phi_learning.model` (a phi_features job's model): stage 1 trains nothing, and the
    SF stage learns over that model; a model the job's config does not describe (another
    dimension, other seeds, other iterations) is refused. The pipeline then runs to its end
    and, run again, reuses every stage."""
    c = tiny(2)
    c.phi_learning.dims = (2, 3)
    trained = phi_learning.run_features(c, str(tmp_path / "features"))
    assert set(trained) == {"phi_2", "phi_3"} and trained["phi_3"]["dim"] == 3
    circle = trained["phi_3"]["heldout_tasks_unexplained"]  # Fig. 6's 19 directions
    assert len(circle) == len(trained["phi_3"]["heldout_tasks"]) == 19
    assert all(0.0 <= t["mean"] <= 1.5 for t in circle)
    c.phi_learning.model = str(tmp_path / "features" / "phi_2")
    with Compiles() as compiles:
        info = phi_learning.train_features(c, str(tmp_path / "job"))
    assert compiles.count == 0 and info == trained["phi_2"]
    assert not (tmp_path / "job" / "phi_model").exists()
    sf, regress = phi_learning.stage_configs(c, str(tmp_path / "job"))
    assert sf.sf.features == regress.regress_w.features == c.phi_learning.model
    c.phi_learning.model = str(tmp_path / "features" / "phi_3")
    refused = r"phi_learning.model=.* allowed a model with dim 2 \(it has 3\)"
    with pytest.raises(ValueError, match=refused):
        phi_learning.train_features(c, str(tmp_path / "job"))
    c.phi_learning.model = str(tmp_path / "features" / "phi_2")
    for field, value, words in [
        ("num_seeds", 3, r"seeds \[0, 1, 2\] \(it has \[0, 1\]\)"),
        ("seed", 5, r"seeds \[5, 6\]"),
    ]:
        other = copy.deepcopy(c)
        setattr(other, field, value)
        with pytest.raises(ValueError, match=words):
            phi_learning.train_features(other, str(tmp_path / "job"))
    other = copy.deepcopy(c)
    other.phi_learning.iterations += 1
    with pytest.raises(ValueError, match=f"iterations {other.phi_learning.iterations} \\(it has"):
        phi_learning.train_features(other, str(tmp_path / "job"))

    # The whole pipeline over the c = 3 model: the SFs of eye(3) over phi_tilde, then w
    # regressed on it; a second run finds every stage done.
    c3 = tiny(3)
    c3.phi_learning.model = str(tmp_path / "features" / "phi_3")
    results = phi_learning.run(c3, str(tmp_path / "job3"), progress=False)
    assert results["phi_model"] == trained["phi_3"]
    lib = library.load(str(tmp_path / "job3" / "sf" / "library"))
    assert lib.num_features == 3 and lib.feature == f"phi_tilde:{c3.phi_learning.model}"
    np.testing.assert_array_equal(lib.policies, np.eye(3))
    assert np.isfinite(results["regress_w"]["final_eval"]["mean"])
    assert np.isfinite(results["phi_model"]["heldout_mse"]["mean"])
    metrics = (tmp_path / "job3" / "regress_w" / "metrics.jsonl").read_text().splitlines()
    assert len(metrics) == 2 and "w_hat_2" in json.loads(metrics[-1])
    again = phi_learning.run(c3, str(tmp_path / "job3"), progress=False)
    assert again["regress_w"] == results["regress_w"]


def test_feature_regression_sharded_has_no_collective():
    """Its seeds are independent: each device collects and regresses only its own (the
    environment's reset and the balanced subset's sorts split over the seeds)."""
    s = feature_learning.Settings(dim=2, iterations=4, fill_iterations=2)
    seeds = parallel.put(np.arange(2, dtype=np.uint32), parallel.per_seed(parallel.seed_mesh(2, 2)))
    compiled = (
        jax.jit(jax.vmap(lambda seed: feature_learning.train(jax.random.key(seed), s, Scavenger())))
        .lower(seeds)
        .compile()
    )
    assert "_spmd" in compiled.as_text()
    assert parallel.collectives(compiled) == []
