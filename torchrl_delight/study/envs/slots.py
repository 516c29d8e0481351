"""Many environments of one task, stepped together: the fast collectors' view of their environments.

Each slot is one environment with its own random stream (seeded by its own seed on its
first reset), so what happens in a slot does not depend on the other slots.
:func:`make_slots` picks the cheapest way to step a task's slots: Gymnasium's
NumPy-vectorised ``CartPoleVectorEnv`` for 8 or more CartPole-v1 slots (one call steps
every slot), one Gymnasium environment per slot otherwise.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv
from gymnasium.utils import seeding

from torchrl_delight.study.envs.tasks import env_rng_state, make_gym_env, set_env_rng_state


class GymSlots:
    """One Gymnasium environment per slot, stepped one after another."""

    def __init__(self, env_id: str, n_slots: int):
        self.envs = [make_gym_env(env_id) for _ in range(n_slots)]
        first = self.envs[0]
        self.max_episode_steps = first.spec.max_episode_steps
        self.observation_size = int(np.prod(first.observation_space.shape))

    def reset(self, slot: int, seed: int | None = None) -> np.ndarray:
        return self.envs[slot].reset(seed=seed)[0]

    def step(self, slots: np.ndarray, actions: np.ndarray):
        """Step ``slots`` with ``actions``; returns their observations, rewards, terminated and truncated flags.

        Rewards keep the environment's float64, as a Gymnasium step gives them.
        """
        n = len(slots)
        obs = np.empty((n, self.observation_size), dtype=np.float32)
        reward = np.empty(n, dtype=np.float64)
        terminated, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
        envs = self.envs
        for j, (slot, action) in enumerate(zip(slots.tolist(), actions.tolist())):
            obs[j], reward[j], terminated[j], truncated[j], _ = envs[slot].step(action)
        return obs, reward, terminated, truncated

    def rng_state(self, slot: int) -> dict:
        return env_rng_state(self.envs[slot])

    def set_rng_state(self, slot: int, state: dict) -> None:
        self.envs[slot].reset(seed=0)  # creates the RNG, then it is overwritten
        set_env_rng_state(self.envs[slot], state)

    def close(self) -> None:
        for env in self.envs:
            env.close()


class CartPoleSlots:
    """CartPole-v1 slots stepped by one call of Gymnasium's ``CartPoleVectorEnv``.

    The vector environment computes every slot's dynamics, rewards and flags; the
    resets are done here, each slot drawing its start state from its own stream as
    a CartPole-v1 environment does (``uniform(-0.05, 0.05)`` for the four state
    variables from ``np_random`` seeded by the reset's seed), so a slot's episodes
    are a Gymnasium CartPole-v1's (``tests/test_collectors.py`` checks trajectories).
    Slots not stepped are advanced by the vector environment anyway and restarted
    before their next episode.
    """

    def __init__(self, n_slots: int):
        spec = gym.spec("CartPole-v1")
        self.max_episode_steps = spec.max_episode_steps
        self.observation_size = 4
        self.env = CartPoleVectorEnv(num_envs=n_slots, max_episode_steps=self.max_episode_steps)
        self.env.reset(seed=0)  # sets up its arrays; every slot is restarted by reset() before use
        self._rngs = [None] * n_slots
        self._actions = np.zeros(n_slots, dtype=np.int64)

    def reset(self, slot: int, seed: int | None = None) -> np.ndarray:
        if seed is not None or self._rngs[slot] is None:
            self._rngs[slot], _ = seeding.np_random(seed)
        env = self.env
        env.state[:, slot] = self._rngs[slot].uniform(low=-0.05, high=0.05, size=(4,))
        env.steps[slot] = 0
        env.prev_done[slot] = False
        return env.state[:, slot].astype(np.float32)

    def step(self, slots: np.ndarray, actions: np.ndarray):
        self._actions[slots] = actions
        obs, reward, terminated, truncated, _ = self.env.step(self._actions)
        return obs[slots], reward[slots], terminated[slots], truncated[slots]

    def rng_state(self, slot: int) -> dict:
        return self._rngs[slot].bit_generator.state

    def set_rng_state(self, slot: int, state: dict) -> None:
        self._rngs[slot], _ = seeding.np_random(0)
        self._rngs[slot].bit_generator.state = state

    def close(self) -> None:
        self.env.close()


# One CartPoleVectorEnv step cost about 55 us here whatever the number of slots, one
# Gymnasium CartPole step about 12 us: the vector environment pays from about 5 slots on.
VECTOR_CARTPOLE_FROM = 8


def make_slots(env_id: str, n_slots: int):
    """``n_slots`` environments of ``env_id``, stepped the cheapest way available."""
    if env_id == "CartPole-v1" and n_slots >= VECTOR_CARTPOLE_FROM:
        return CartPoleSlots(n_slots)
    return GymSlots(env_id, n_slots)
