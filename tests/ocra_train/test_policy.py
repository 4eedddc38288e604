"""The diffusion policy: every variant builds and predicts, it overfits, and it is deterministic."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from ocra_policy.config import VARIANTS, variant_policy
from ocra_policy.observation import ACTION, TACTILE, TACTILE_FEATURES, TACTILE_TOTALS
from ocra_train.synthetic import build_synthetic_dataset, tiny_policy_params, write_tiny_tactile_encoder
from ocra_train.train import build_policy, cache_tactile_features, policy_config
from ocra_train.windows import PolicyDataset, open_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("policy")
    ds = build_synthetic_dataset(root, "toy", episodes=4, n_frames=16)
    enc = write_tiny_tactile_encoder(root / "tactile_encoder")
    return ds, enc


def _make(setup, variant="ours", seed=0, **overrides):
    ds, enc = setup
    params = variant_policy(tiny_policy_params(enc, **overrides), variant)
    config = policy_config(params, open_dataset(ds)[1], "toy", variant)
    policy = build_policy(config, ds, str(enc), seed)
    data = PolicyDataset(ds, "train", [*config.input_keys, ACTION], config.horizon, config.n_obs_steps, config.n_action_steps)
    return policy, data


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_variant_trains_a_step_and_predicts(setup, variant):
    policy, data = _make(setup, variant)
    c = policy.config
    assert (c.obs, c.tactile, c.fusion) == tuple(
        getattr(variant_policy(tiny_policy_params(setup[1]), variant), k) for k in ("obs", "tactile", "fusion"))
    loss = policy.compute_loss(data.batch(torch.arange(4)))
    loss.backward()
    assert torch.isfinite(loss)
    obs = {k: v.numpy() for k, v in data.batch(torch.arange(1)).items() if k != ACTION}
    one = {k: v[0] for k, v in obs.items()}
    actions = policy.predict(one, seed=0)
    assert actions.shape == (c.n_action_steps, 10) and actions.dtype == np.float32
    assert policy.predict(obs, seed=0).shape == (1, c.n_action_steps, 10)  # batched input


def test_predict_is_deterministic_for_a_seed(setup):
    policy, data = _make(setup)
    obs = {k: v[0].numpy() for k, v in data.batch(torch.arange(1)).items() if k != ACTION}
    a = policy.predict(obs, seed=3)
    np.testing.assert_array_equal(a, policy.predict(obs, seed=3))
    assert not np.array_equal(a, policy.predict(obs, seed=4))
    with pytest.raises(KeyError, match="observation.tactile"):
        policy.predict({k: v for k, v in obs.items() if k != "observation.tactile"})


def test_pad_totals_are_standardised_with_the_train_split(setup):
    """The load projection sees each pad's total force at unit scale, not a few hundredths."""
    policy, data = _make(setup)
    frames = data.data[TACTILE][data.frames()]
    totals = frames.double().sum(dim=(-1, -2)).reshape(len(frames), -1)
    z = policy.normalizer.normalize(TACTILE_TOTALS, totals.float())
    torch.testing.assert_close(z.mean(0), torch.zeros(6), atol=1e-4, rtol=0)
    varies = totals.std(0) > 1e-3  # a constant total is only centred (normalize.EPS)
    assert varies.any()
    torch.testing.assert_close(z.std(0, unbiased=False)[varies], torch.ones(int(varies.sum())), atol=1e-3, rtol=0)
    feats = cache_tactile_features(policy, {TACTILE: frames[:3]})
    torch.testing.assert_close(feats[:, -6:], totals[:3].float(), rtol=1e-5, atol=1e-6)  # newtons in the cache
    del policy.normalizer.scale[TACTILE_TOTALS]
    with pytest.raises(KeyError, match="retrain"):
        policy.encode_observation(data.batch(torch.arange(2)))


def test_initialisation_is_deterministic_for_a_seed(setup):
    a, _ = _make(setup, seed=1)
    b, _ = _make(setup, seed=1)
    for (n, p), (_, q) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(p, q), n


def test_scratch_tactile_differs_from_pretrained(setup):
    pre, _ = _make(setup, "ours")
    scratch, _ = _make(setup, "ours_wo_pretrain")
    w = "tactile_encoder.vit.blocks.0.qkv.weight"
    assert not torch.equal(pre.state_dict()[w], scratch.state_dict()[w])


def test_cached_tactile_features_match_the_raw_path(setup):
    policy, data = _make(setup)
    policy.eval()
    feats = cache_tactile_features(policy, data.data)
    rows = torch.arange(5)
    raw = data.batch(rows)
    cached = data.batch(rows, {TACTILE_FEATURES: feats})
    cached.pop("observation.tactile")
    torch.testing.assert_close(policy.encode_observation(raw), policy.encode_observation(cached), atol=1e-5, rtol=1e-5)


def test_loss_decreases_on_a_tiny_overfit_problem(setup):
    # predicting the clean chunk makes the optimum reachable; epsilon targets stay noisy
    policy, data = _make(setup, "ours_wo_tactile", prediction_type="sample")
    batch = data.batch(torch.arange(8))
    opt = torch.optim.AdamW(policy.parameters(), lr=3e-3)
    torch.manual_seed(0)
    first = np.mean([policy.compute_loss(batch).item() for _ in range(5)])
    for _ in range(80):
        loss = policy.compute_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    torch.manual_seed(0)
    last = np.mean([policy.compute_loss(batch).item() for _ in range(5)])
    assert last < 0.3 * first, (first, last)


def test_prediction_type_sample(setup):
    policy, data = _make(setup, "ours_wo_tactile", prediction_type="sample")
    assert policy.scheduler.config.prediction_type == "sample"
    obs = {k: v[0].numpy() for k, v in data.batch(torch.arange(1)).items() if k != ACTION}
    assert np.isfinite(policy.predict(obs)).all()


def test_policy_config_round_trip(setup):
    from ocra_policy.config import PolicyConfig

    policy, _ = _make(setup)
    c = policy.config
    assert PolicyConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="schema"):
        PolicyConfig.from_dict({**c.to_dict(), "schema": "other"})
    with pytest.raises(ValueError):
        dataclasses.replace(c, obs="depth")


def test_observed_motion_matches_the_relative_action_layout():
    from pipeline.actions import actions_from_poses, pose_to_state
    from ocra_policy.policy import observed_motion
    from pipeline.geometry.se3 import make_T, so3_exp

    rng = np.random.default_rng(0)
    poses = np.stack([make_T(so3_exp(rng.normal(0, 0.3, 3)), rng.normal(0, 0.2, 3)) for _ in range(3)])
    states = torch.tensor(pose_to_state(poses), dtype=torch.float32)[None]
    expected = actions_from_poses(poses, np.zeros(3), "relative")[:2, :9]
    np.testing.assert_allclose(observed_motion(states)[0].numpy(), expected, atol=1e-5)


def test_shared_parts_start_identical_across_variants(setup):
    ours, _ = _make(setup, "ours", seed=2)
    no_touch, _ = _make(setup, "ours_wo_tactile", seed=2)
    a, b = ours.state_dict(), no_touch.state_dict()
    for k in b:
        if k.startswith(("cloud_encoder", "state_encoder", "motion_encoder")):
            assert torch.equal(a[k], b[k]), k


def test_per_channel_resfilm_alpha(setup):
    policy, _ = _make(setup, "ours", resfilm_alpha="per_channel")
    assert policy.fusion.alpha.shape == (16,) and not policy.fusion.alpha.any()


def test_touch_enters_only_the_latest_steps(setup):
    policy, data = _make(setup, "ours")
    assert policy.config.tactile_obs_steps == 1
    with torch.no_grad():
        policy.fusion.alpha.fill_(1.0)  # open the gate so touch changes the output
    obs = {k: v[0].numpy() for k, v in data.batch(torch.arange(20, 21)).items() if k != ACTION}
    base = policy.predict(obs, seed=0)
    older = {**obs, "observation.tactile": obs["observation.tactile"].copy()}
    older["observation.tactile"][0] += 1.0
    np.testing.assert_array_equal(policy.predict(older, seed=0), base)
    latest = {**obs, "observation.tactile": obs["observation.tactile"].copy()}
    latest["observation.tactile"][-1] += 1.0
    assert not np.array_equal(policy.predict(latest, seed=0), base)
