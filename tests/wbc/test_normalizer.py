"""wbc.normalizer: Welford statistics against numpy, and the disabled normaliser."""

import jax.numpy as jnp
import numpy as np

from wbc.normalizer import ObsNormalizer, RunningStats


def test_running_stats_matches_numpy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(2.0, 3.0, (50, 4)), rng.normal(-1.0, 0.5, (30, 4))
    stats = RunningStats.create(4).update(jnp.asarray(a)).update(jnp.asarray(b))
    both = np.concatenate([a, b])
    np.testing.assert_allclose(stats.count, 80)
    np.testing.assert_allclose(stats.mean, both.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats.std(), both.std(0), rtol=1e-4)
    z = stats.normalize(jnp.asarray(both), clip=100.0)
    np.testing.assert_allclose(np.asarray(z).mean(0), 0.0, atol=1e-4)
    np.testing.assert_allclose(stats.normalize(jnp.full((4,), 1e6), clip=5.0), 5.0)
    # Before any data the normaliser is the identity.
    np.testing.assert_allclose(
        RunningStats.create(2).normalize(jnp.array([3.0, -4.0]), 10.0), [3.0, -4.0]
    )


def test_obs_normalizer_disabled_is_identity():
    norm = ObsNormalizer.create(2, 3, enabled=False).update(jnp.ones((4, 2)) * 7, jnp.ones((4, 3)))
    assert float(norm.actor.count) == 0.0
    np.testing.assert_allclose(norm.normalize_actor(jnp.array([7.0, 8.0])), [7.0, 8.0])
