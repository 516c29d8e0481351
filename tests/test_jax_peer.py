"""The JAX peer of the population benchmark (``benchmarks/jax_peer.py``, the ``bench-jax`` extra):
its CartPole follows Gymnasium's."""

import gymnasium as gym
import numpy as np
import pytest

from training import ROOT

jax = pytest.importorskip("jax", reason="the bench-jax extra is not installed")


@pytest.fixture
def jax_peer(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import jax_peer

    return jax_peer


def test_the_peers_cartpole_follows_gymnasiums_trajectory(jax_peer):
    env = gym.make("CartPole-v1").unwrapped
    rng = np.random.default_rng(0)
    for episode in range(5):
        env.reset(seed=episode)
        state = np.asarray(env.state, dtype=np.float32)
        peer_state = jax.numpy.asarray(state)
        for _ in range(500):
            action = int(rng.integers(2))
            observation, _, terminated, _, _ = env.step(action)
            peer_state, peer_terminated = jax_peer.cartpole_step(peer_state, action)
            np.testing.assert_allclose(np.asarray(peer_state), observation, rtol=1e-4, atol=1e-5)
            assert bool(peer_terminated) == terminated
            if terminated:
                break
