"""GAE, PPO loss pieces, Gaussian helpers and the adaptive LR rule."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.base import ObservationSpec
from wbc.networks import (
    NetworkConfig,
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
    make_networks,
)
from wbc.ppo.config import PPOConfig
from wbc.ppo.losses import PPOBatch, clipped_surrogate, compute_gae, ppo_loss, value_loss
from wbc.ppo.train import adapt_learning_rate


def test_gae_three_steps_with_termination_and_truncation():
    # Column 0: step 1 terminates (no bootstrap from its pre-reset successor, value 4.0, and no
    # advantage carried across it), step 2 is truncated (bootstraps from V(s'_2) = 2.0).
    # Column 1: no episode end; the last step bootstraps from V(s_3) = 2.0.
    rewards = jnp.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    values = jnp.array([[0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])
    next_values = jnp.array([[1.0, 0.0], [4.0, 0.0], [2.0, 2.0]])
    dones = jnp.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    truncs = jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    adv, ret = compute_gae(rewards, values, next_values, dones, truncs, gamma=0.5, gae_lambda=0.5)
    # delta = r + 0.5 (1 - term) V' - V;  A_t = delta_t + 0.25 (1 - done_t) A_{t+1}
    # col 0: delta = [1.0, 1.0, 2.5]; A2 = 2.5, A1 = 1.0 (done), A0 = 1.0 + 0.25 * 1.0 = 1.25
    # col 1: delta = [1, 1, 2];       A2 = 2,   A1 = 1.5,          A0 = 1 + 0.25 * 1.5 = 1.375
    np.testing.assert_allclose(adv, [[1.25, 1.375], [1.0, 1.5], [2.5, 2.0]], rtol=1e-6)
    np.testing.assert_allclose(ret, adv + values, rtol=1e-6)


def test_clipped_surrogate_by_hand():
    ratio = jnp.array([0.5, 1.0, 1.5])
    adv = jnp.array([1.0, -1.0, 2.0])
    loss, clip_frac = clipped_surrogate(jnp.log(ratio), adv, clip_eps=0.2)
    # min(r A, clip(r) A) = [min(0.5, 0.8), -1, min(3.0, 2.4)] = [0.5, -1, 2.4]
    np.testing.assert_allclose(loss, -(0.5 - 1.0 + 2.4) / 3, rtol=1e-6)
    np.testing.assert_allclose(clip_frac, 2 / 3, rtol=1e-6)


def test_value_loss_clipped_and_plain():
    v, old, ret = jnp.array([1.0, 3.0]), jnp.array([0.0, 2.0]), jnp.array([2.0, 2.0])
    # clipped values [0.5, 2.5] -> errors [2.25, 0.25]; plain errors [1, 1]; max -> [2.25, 1]
    np.testing.assert_allclose(value_loss(v, old, ret, 0.5), 1.625, rtol=1e-6)
    np.testing.assert_allclose(value_loss(v, old, ret, None), 1.0, rtol=1e-6)


def test_gaussian_helpers():
    zero = jnp.zeros((1,))
    np.testing.assert_allclose(
        gaussian_log_prob(zero, zero, zero), -0.5 * np.log(2 * np.pi), rtol=1e-6
    )
    np.testing.assert_allclose(gaussian_entropy(zero), 0.5 * (1 + np.log(2 * np.pi)), rtol=1e-6)
    np.testing.assert_allclose(gaussian_kl(zero, zero, zero, zero), 0.0, atol=1e-7)
    np.testing.assert_allclose(gaussian_kl(zero, zero, jnp.ones((1,)), zero), 0.5, rtol=1e-6)
    # KL(N(0, 1) || N(0, e^2)) = 1 + 1 / (2 e^2) - 0.5
    np.testing.assert_allclose(
        gaussian_kl(zero, zero, zero, jnp.ones((1,))), 0.5 + 0.5 * np.exp(-2.0), rtol=1e-6
    )


def _on_policy_batch(nets, params, n, key):
    k_obs, k_crit, k_act, k_adv = jax.random.split(key, 4)
    obs_a = jax.random.normal(k_obs, (n, nets.obs_spec.actor))
    obs_c = jax.random.normal(k_crit, (n, nets.obs_spec.critic))
    mean, log_std = nets.policy(params, obs_a)
    action = mean + jnp.exp(log_std) * jax.random.normal(k_act, mean.shape)
    value = nets.value(params, obs_c)
    adv = jax.random.normal(k_adv, (n,))
    return PPOBatch(
        obs_actor=obs_a,
        obs_critic=obs_c,
        action=action,
        log_prob=gaussian_log_prob(action, mean, log_std),
        action_mean=mean,
        action_log_std=log_std,
        value=value,
        advantage=adv,
        returns=value + adv,
    )


def test_ppo_loss_on_policy_pieces():
    cfg = dataclasses.replace(PPOConfig().smoke(), entropy_coef=0.01, value_coef=0.5)
    cfg_raw = dataclasses.replace(cfg, normalize_advantage=False)
    nets = make_networks(NetworkConfig().smoke(), ObservationSpec(actor=3, critic=5), 2)

    @jax.jit
    def run(key):
        params = nets.init(key)
        batch = _on_policy_batch(nets, params, 64, jax.random.fold_in(key, 1))
        loss, m = ppo_loss(params, batch, nets=nets, cfg=cfg)
        # Zero advantages and returns == values: the entropy bonus is the only log_std gradient.
        flat = batch.replace(advantage=jnp.zeros(64), returns=batch.value)
        grads = jax.grad(lambda p: ppo_loss(p, flat, nets=nets, cfg=cfg_raw)[0])(params)
        return batch, loss, m, grads

    batch, loss, m, grads = run(jax.random.PRNGKey(0))
    # On-policy: ratio 1, KL 0, no clipping, and normalised advantages have mean 0.
    np.testing.assert_allclose(m["train/approx_kl"], 0.0, atol=1e-6)
    np.testing.assert_allclose(m["train/clip_fraction"], 0.0)
    np.testing.assert_allclose(m["train/policy_loss"], 0.0, atol=1e-6)
    np.testing.assert_allclose(m["train/value_loss"], jnp.mean(batch.advantage**2), rtol=1e-5)
    np.testing.assert_allclose(m["train/entropy"], 2 * 0.5 * (1 + np.log(2 * np.pi)), rtol=1e-5)
    np.testing.assert_allclose(
        loss,
        m["train/policy_loss"] + 0.5 * m["train/value_loss"] - 0.01 * m["train/entropy"],
        rtol=1e-5,
    )
    np.testing.assert_allclose(grads["actor"]["log_std"], -0.01, rtol=1e-5)


def test_adaptive_learning_rate_rule():
    cfg = PPOConfig(
        learning_rate=1e-3, desired_kl=0.01, min_learning_rate=1e-5, max_learning_rate=1e-2
    )
    lr = jnp.asarray(1e-3)
    np.testing.assert_allclose(
        adapt_learning_rate(lr, jnp.asarray(0.03), cfg), 1e-3 / 1.5, rtol=1e-6
    )
    np.testing.assert_allclose(adapt_learning_rate(lr, jnp.asarray(0.001), cfg), 1.5e-3, rtol=1e-6)
    np.testing.assert_allclose(adapt_learning_rate(lr, jnp.asarray(0.01), cfg), 1e-3, rtol=1e-6)
    np.testing.assert_allclose(adapt_learning_rate(lr, jnp.asarray(0.0), cfg), 1e-3, rtol=1e-6)
    np.testing.assert_allclose(
        adapt_learning_rate(jnp.asarray(1e-2), jnp.asarray(0.0001), cfg), 1e-2
    )
    np.testing.assert_allclose(adapt_learning_rate(jnp.asarray(1e-5), jnp.asarray(1.0), cfg), 1e-5)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"num_minibatches": 7}, "divisible by num_minibatches"),
        ({"gamma": 1.5}, "gamma"),
        ({"lr_schedule": "cosine"}, "lr_schedule"),
        ({"num_envs": 0}, "num_envs"),
        ({"value_clip": -1.0}, "value_clip"),
        ({"learning_rate": 1.0}, "max_learning_rate"),
    ],
)
def test_config_validation(changes, match):
    with pytest.raises(ValueError, match=match):
        PPOConfig(**changes)


def test_config_json_round_trip():
    cfg = PPOConfig().smoke()
    assert PPOConfig.from_dict(cfg.to_dict()) == cfg
    import json

    assert PPOConfig.from_dict(json.loads(cfg.to_json())) == cfg
    with pytest.raises(ValueError, match="unknown fields"):
        PPOConfig.from_dict({"num_env": 3})
    with pytest.raises(ValueError, match="actor_hidden"):
        NetworkConfig(actor_hidden=())


def test_batch_carries_the_transition_experience_fields():
    from wbc.types import Experience, Transition

    names = [f.name for f in dataclasses.fields(Experience)]
    fields = {n: jnp.full((2, 3), float(i)) for i, n in enumerate(names)}
    rest = {n: jnp.zeros((2, 3)) for n in ("next_value", "reward", "done", "truncated")}
    traj = Transition(**fields, **rest, episode_return=jnp.zeros(3), episode_length=jnp.zeros(3))
    batch = PPOBatch(**traj.experience(), advantage=jnp.ones((2, 3)), returns=jnp.ones((2, 3)))
    for i, n in enumerate(names):
        np.testing.assert_array_equal(getattr(batch, n), float(i))
    assert [f.name for f in dataclasses.fields(PPOBatch)] == [*names, "advantage", "returns"]
