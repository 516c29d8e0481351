"""Many environments of one task, stepped together: the fast collectors' view of their environments.

Each slot is one environment with its own random stream (seeded by its own seed on its
first reset), so what happens in a slot does not depend on the other slots.
:func:`make_slots` picks the cheapest way to step a task's slots: CartPole-v1's
dynamics as NumPy arrays for 3 or more CartPole-v1 slots (one set of array operations
steps every slot), one Gymnasium environment per slot otherwise.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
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
        # Discrete actions go as Python ints; a continuous action as its row (a float32 array).
        for j, (slot, action) in enumerate(zip(slots.tolist(), actions.tolist() if actions.ndim == 1 else actions)):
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
    """CartPole-v1 slots whose dynamics are computed for every slot at once, as NumPy arrays.

    The physics are CartPole-v1's (Barto, Sutton and Anderson 1983, Euler steps of 0.02
    s; the same float64 operations in the same order as Gymnasium's ``CartPoleEnv`` and
    ``CartPoleVectorEnv``), so a slot's episodes are bitwise a Gymnasium CartPole-v1's
    (``tests/test_collectors.py`` checks trajectories). Each slot draws its start state
    from its own stream as CartPole-v1 does (``uniform(-0.05, 0.05)`` for the four state
    variables from ``np_random`` seeded by the reset's seed). Slots not stepped are
    advanced anyway and restarted before their next episode.
    """

    GRAVITY, MASS_CART, MASS_POLE, HALF_LENGTH, FORCE, TAU = 9.8, 1.0, 0.1, 0.5, 10.0, 0.02
    X_LIMIT, THETA_LIMIT = 2.4, 12 * 2 * math.pi / 360
    _TOTAL_MASS, _POLE_MOMENT = MASS_POLE + MASS_CART, MASS_POLE * HALF_LENGTH
    _FORCES = np.array([-FORCE, FORCE])  # action 0 pushes left, 1 right

    def __init__(self, n_slots: int):
        self.max_episode_steps = gym.spec("CartPole-v1").max_episode_steps
        self.observation_size = 4
        self.state = np.zeros((4, n_slots))  # x, x_dot, theta, theta_dot
        self.steps = np.zeros(n_slots, dtype=np.int64)
        self._rngs = [None] * n_slots
        self._force = np.zeros(n_slots)
        self._rates = np.zeros((4, n_slots))
        self._rewards = np.ones(n_slots)  # 1 for every step, the last included
        self._rewards.flags.writeable = False

    def reset(self, slot: int, seed: int | None = None) -> np.ndarray:
        if seed is not None or self._rngs[slot] is None:
            self._rngs[slot], _ = seeding.np_random(seed)
        self.state[:, slot] = self._rngs[slot].uniform(low=-0.05, high=0.05, size=(4,))
        self.steps[slot] = 0
        return self.state[:, slot].astype(np.float32)

    def step(self, slots: np.ndarray, actions: np.ndarray):
        self._force[slots] = self._FORCES[actions]
        x, x_dot, theta, theta_dot = self.state
        cos, sin = np.cos(theta), np.sin(theta)
        temp = (self._force + self._POLE_MOMENT * np.square(theta_dot) * sin) / self._TOTAL_MASS
        theta_acc = (self.GRAVITY * sin - cos * temp) / (
            self.HALF_LENGTH * (4.0 / 3.0 - self.MASS_POLE * np.square(cos) / self._TOTAL_MASS)
        )
        x_acc = temp - self._POLE_MOMENT * theta_acc * cos / self._TOTAL_MASS
        # Euler: every variable moves by TAU times its rate before this step.
        rates = self._rates
        rates[0], rates[1], rates[2], rates[3] = x_dot, x_acc, theta_dot, theta_acc
        rates *= self.TAU
        self.state += rates
        self.steps += 1
        state = self.state[:, slots]
        terminated = (np.abs(state[0]) > self.X_LIMIT) | (np.abs(state[2]) > self.THETA_LIMIT)
        truncated = self.steps[slots] >= self.max_episode_steps
        return state.T.astype(np.float32), self._rewards[: len(slots)], terminated, truncated

    def rng_state(self, slot: int) -> dict:
        return self._rngs[slot].bit_generator.state

    def set_rng_state(self, slot: int, state: dict) -> None:
        self._rngs[slot], _ = seeding.np_random(0)
        self._rngs[slot].bit_generator.state = state

    def close(self) -> None:
        pass


# benchmarks/cartpole_slots.py, here: CartPoleSlots about 15-16 us a step for 1 to 16
# slots, one Gymnasium CartPole per slot 7.6 us a slot (14.3 for 2): arrays pay from 3.
VECTOR_CARTPOLE_FROM = 3


def make_slots(env_id: str, n_slots: int):
    """``n_slots`` environments of ``env_id``, stepped the cheapest way available."""
    if env_id == "CartPole-v1" and n_slots >= VECTOR_CARTPOLE_FROM:
        return CartPoleSlots(n_slots)
    return GymSlots(env_id, n_slots)
