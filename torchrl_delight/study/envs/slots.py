"""Many environments of one task, stepped together: the fast collectors' view of their environments.

Each slot is one environment with its own random stream (seeded by its own seed on its
first reset), so what happens in a slot does not depend on the other slots.
:func:`make_slots` picks the cheapest way to step a task's slots: for CartPole-v1 and
Acrobot-v1, their dynamics as one compiled loop over the slots stepped (bitwise
Gymnasium's); one Gymnasium environment per slot for the other tasks.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding

from torchrl_delight.study.envs.tasks import (
    env_episode_state, env_rng_state, make_gym_env, set_env_episode_state, set_env_rng_state,
)
from torchrl_delight.study.jit import compiled


def slot_index(slots: np.ndarray, n_slots: int) -> np.ndarray | slice:
    """``slots`` (sorted, distinct) as an index: a slice where it is every one of ``n_slots``,
    which reads and writes arrays faster than an index array does."""
    return slice(None) if len(slots) == n_slots else slots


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

    def episode_state(self, slot: int) -> dict | None:
        """The slot's episode in progress as plain values, where its env can keep one (a DeepMind
        Control Suite task); None otherwise, or between episodes."""
        return env_episode_state(self.envs[slot])

    def set_episode_state(self, slot: int, state: dict) -> np.ndarray:
        """Continue the slot's episode ``state`` holds (after :meth:`set_rng_state`, which it leaves
        as it was); returns its current observation (float32, as :meth:`step` gives them)."""
        return set_env_episode_state(self.envs[slot], state).astype(np.float32)

    def close(self) -> None:
        for env in self.envs:
            env.close()


class CartPoleSlots:
    """CartPole-v1 slots stepped by one compiled loop over the stepped slots (Numba).

    The physics are CartPole-v1's (Barto, Sutton and Anderson 1983, Euler steps of 0.02
    s; the same float64 operations in the same order as Gymnasium's ``CartPoleEnv``,
    compiled without fast-math, so nothing is reassociated or fused), so a slot's
    episodes are bitwise a Gymnasium CartPole-v1's (``tests/test_collectors.py`` checks
    trajectories, to the 500-step truncation). Each slot draws its start state from
    its own stream as CartPole-v1 does (``uniform(-0.05, 0.05)`` for the four state
    variables from ``np_random`` seeded by the reset's seed).

    Why compiled: a Gymnasium CartPole step (with its wrappers) costs about 20 us here
    and the same dynamics as NumPy array operations about 25 us for any number of
    slots, nearly all of it per-call overhead; the compiled loop a few us for 1-16
    slots (``python benchmarks/cartpole_slots.py``). Numba is imported, and the loop
    loaded from its on-disk cache (compiled on the first run), when the first
    compiled slots are made (:func:`compiled`): about 0.6 s of a run's start-up.
    """

    def __init__(self, n_slots: int):
        self._step = compiled(_cartpole_step, CARTPOLE_SIGNATURE)
        self.max_episode_steps = gym.spec("CartPole-v1").max_episode_steps
        self.observation_size = 4
        self.state = np.zeros((4, n_slots))  # x, x_dot, theta, theta_dot
        self.steps = np.zeros(n_slots, dtype=np.int64)
        self._rngs = [None] * n_slots
        self._rewards = np.ones(n_slots)  # 1 for every step, the last included
        self._rewards.flags.writeable = False

    def reset(self, slot: int, seed: int | None = None) -> np.ndarray:
        if seed is not None or self._rngs[slot] is None:
            self._rngs[slot], _ = seeding.np_random(seed)
        self.state[:, slot] = self._rngs[slot].uniform(low=-0.05, high=0.05, size=(4,))
        self.steps[slot] = 0
        return self.state[:, slot].astype(np.float32)

    def step(self, slots: np.ndarray, actions: np.ndarray):
        n = len(slots)
        obs = np.empty((n, 4), dtype=np.float32)
        terminated, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
        self._step(
            self.state, self.steps, np.ascontiguousarray(slots, dtype=np.int64),
            np.ascontiguousarray(actions, dtype=np.int64), self.max_episode_steps, obs, terminated, truncated,
        )
        return obs, self._rewards[:n], terminated, truncated

    def rng_state(self, slot: int) -> dict:
        return self._rngs[slot].bit_generator.state

    def set_rng_state(self, slot: int, state: dict) -> None:
        self._rngs[slot], _ = seeding.np_random(0)
        self._rngs[slot].bit_generator.state = state

    def episode_state(self, slot: int) -> None:
        """No episode in progress is kept (a checkpoint starts the slot's next episode afresh)."""
        return None

    def close(self) -> None:
        pass


# CartPole-v1's constants (Gymnasium's CartPoleEnv); module globals, which Numba compiles in as constants.
GRAVITY, MASS_CART, MASS_POLE, HALF_LENGTH, FORCE, TAU = 9.8, 1.0, 0.1, 0.5, 10.0, 0.02
TOTAL_MASS, POLE_MOMENT = MASS_POLE + MASS_CART, MASS_POLE * HALF_LENGTH
X_LIMIT, THETA_LIMIT = 2.4, 12 * 2 * math.pi / 360
CARTPOLE_SIGNATURE = "void(float64[:, ::1], int64[::1], int64[::1], int64[::1], int64, float32[:, ::1], boolean[::1], boolean[::1])"


def _cartpole_step(state, steps, slots, actions, max_steps, obs, terminated, truncated):
    """One CartPole-v1 step of each of ``slots`` (action 0 pushes left, 1 right), written as
    Gymnasium's ``CartPoleEnv.step`` computes it; fills ``obs``, ``terminated``, ``truncated``."""
    for j in range(slots.shape[0]):
        s = slots[j]
        x, x_dot, theta, theta_dot = state[0, s], state[1, s], state[2, s], state[3, s]
        force = FORCE if actions[j] == 1 else -FORCE
        cos, sin = math.cos(theta), math.sin(theta)
        temp = (force + POLE_MOMENT * (theta_dot * theta_dot) * sin) / TOTAL_MASS
        theta_acc = (GRAVITY * sin - cos * temp) / (HALF_LENGTH * (4.0 / 3.0 - MASS_POLE * (cos * cos) / TOTAL_MASS))
        x_acc = temp - POLE_MOMENT * theta_acc * cos / TOTAL_MASS
        # Euler: every variable moves by TAU times its rate before this step.
        x, x_dot, theta, theta_dot = x + TAU * x_dot, x_dot + TAU * x_acc, theta + TAU * theta_dot, theta_dot + TAU * theta_acc
        state[0, s], state[1, s], state[2, s], state[3, s] = x, x_dot, theta, theta_dot
        steps[s] += 1
        obs[j, 0], obs[j, 1], obs[j, 2], obs[j, 3] = x, x_dot, theta, theta_dot
        terminated[j] = abs(x) > X_LIMIT or abs(theta) > THETA_LIMIT
        truncated[j] = steps[s] >= max_steps


class AcrobotSlots:
    """Acrobot-v1 slots stepped by one compiled loop over the stepped slots (Numba).

    The physics are Acrobot-v1's (Sutton 1996, the "book" equations, RK4 over one 0.2 s
    step, no torque noise), written as Gymnasium's ``AcrobotEnv`` writes them: the same
    float64 operations in the same order, its squares through the C library's ``pow``
    as its scalar code computes them, so a slot's episodes are bitwise a Gymnasium
    Acrobot-v1's (``tests/test_collectors.py`` checks trajectories). Start states are
    drawn as Acrobot-v1 draws them (``uniform(-0.1, 0.1)`` for the four state variables,
    as float32, from ``np_random`` seeded by the reset's seed). One Gymnasium Acrobot
    step costs about 40-60 us here, nearly all of it four Python calls of the equations.
    """

    def __init__(self, n_slots: int):
        self._step = compiled(_acrobot_step, ACROBOT_SIGNATURE)
        self.max_episode_steps = gym.spec("Acrobot-v1").max_episode_steps
        self.observation_size = 6
        self.state = np.zeros((n_slots, 4))  # theta1, theta2, dtheta1, dtheta2
        self.steps = np.zeros(n_slots, dtype=np.int64)
        self._rngs = [None] * n_slots

    def reset(self, slot: int, seed: int | None = None) -> np.ndarray:
        if seed is not None or self._rngs[slot] is None:
            self._rngs[slot], _ = seeding.np_random(seed)
        state = self._rngs[slot].uniform(low=-0.1, high=0.1, size=(1, 4)).astype(np.float32)
        self.state[slot] = state[0]
        self.steps[slot] = 0
        # Gymnasium's start state is float32, so its first observation's cos and sin are float32's.
        theta1, theta2 = state[:, 0], state[:, 1]
        return np.stack([np.cos(theta1), np.sin(theta1), np.cos(theta2), np.sin(theta2), state[:, 2], state[:, 3]], 1)[0]

    def step(self, slots: np.ndarray, actions: np.ndarray):
        n = len(slots)
        obs, reward = np.empty((n, 6), dtype=np.float32), np.empty(n)
        terminated, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
        self._step(
            self.state, self.steps, np.ascontiguousarray(slots, dtype=np.int64),
            np.ascontiguousarray(actions, dtype=np.int64), self.max_episode_steps, 2.0, obs, reward, terminated, truncated,
        )
        return obs, reward, terminated, truncated

    rng_state = CartPoleSlots.rng_state
    set_rng_state = CartPoleSlots.set_rng_state
    episode_state = CartPoleSlots.episode_state
    close = CartPoleSlots.close


# Acrobot-v1's constants (Gymnasium's AcrobotEnv, the "book" dynamics).
ACROBOT_DT, MAX_VEL_1, MAX_VEL_2 = 0.2, 4 * math.pi, 9 * math.pi
LINK_LENGTH_1, LINK_MASS_1, LINK_MASS_2, LINK_COM_POS_1, LINK_COM_POS_2, LINK_MOI = 1.0, 1.0, 1.0, 0.5, 0.5, 1.0
ACROBOT_SIGNATURE = (
    "void(float64[:, ::1], int64[::1], int64[::1], int64[::1], int64, float64,"
    " float32[:, ::1], float64[::1], boolean[::1], boolean[::1])"
)


def _acrobot_step(state, steps, slots, actions, max_steps, two, obs, reward, terminated, truncated):
    """One Acrobot-v1 step of each of ``slots`` (actions 0, 1, 2: torque -1, 0, +1), as Gymnasium's
    ``AcrobotEnv.step`` computes it (``rk4`` over its ``_dsdt``, ``wrap``, ``bound``); fills ``obs``,
    ``reward``, ``terminated``, ``truncated``.

    ``two`` is 2.0, passed in so that the compiler cannot turn ``pow(x, 2)`` into ``x * x``:
    the two differ in the last bit for about 1 in 1,200 values, and Gymnasium squares
    NumPy scalars, which calls the C library's ``pow``.
    """
    m1, m2, l1, lc1, lc2 = LINK_MASS_1, LINK_MASS_2, LINK_LENGTH_1, LINK_COM_POS_1, LINK_COM_POS_2
    I1, I2, g, pi = LINK_MOI, LINK_MOI, 9.8, math.pi
    dt = ACROBOT_DT - 0  # Gymnasium integrates over t = [0, dt]
    dt2 = dt / 2.0
    y0, y, k = np.empty(5), np.empty(5), np.empty((4, 5))
    for j in range(slots.shape[0]):
        s = slots[j]
        y0[:4] = state[s]
        y0[4] = actions[j] - 1.0  # the torque
        y[:] = y0
        for stage in range(4):  # RK4: the derivatives at y0, then at y0 + (dt/2, dt/2, dt) times the last ones
            theta1, theta2, dtheta1, dtheta2, a = y[0], y[1], y[2], y[3], y[4]
            cos2, sin2 = math.cos(theta2), math.sin(theta2)  # Gymnasium computes each again where used: the same values
            d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * cos2) + I1 + I2
            d2 = m2 * (lc2**2 + l1 * lc2 * cos2) + I2
            phi2 = m2 * lc2 * g * math.cos(theta1 + theta2 - pi / 2.0)
            phi1 = (
                -m2 * l1 * lc2 * math.pow(dtheta2, two) * sin2
                - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin2
                + (m1 * lc1 + m2 * l1) * g * math.cos(theta1 - pi / 2)
                + phi2
            )
            ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * math.pow(dtheta1, two) * sin2 - phi2) / (
                m2 * lc2**2 + I2 - math.pow(d2, two) / d1
            )
            ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
            k[stage, 0], k[stage, 1], k[stage, 2], k[stage, 3], k[stage, 4] = dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0
            step = dt if stage == 2 else dt2
            for i in range(5):
                y[i] = y0[i] + step * k[stage, i]
        for i in range(4):
            y[i] = y0[i] + dt / 6.0 * (k[0, i] + 2 * k[1, i] + 2 * k[2, i] + k[3, i])
        for i in range(2):  # wrap the angles into [-pi, pi]
            while y[i] > pi:
                y[i] = y[i] - 2 * pi
            while y[i] < -pi:
                y[i] = y[i] + 2 * pi
        y[2], y[3] = min(max(y[2], -MAX_VEL_1), MAX_VEL_1), min(max(y[3], -MAX_VEL_2), MAX_VEL_2)
        state[s] = y[:4]
        steps[s] += 1
        obs[j, 0], obs[j, 1], obs[j, 2], obs[j, 3] = math.cos(y[0]), math.sin(y[0]), math.cos(y[1]), math.sin(y[1])
        obs[j, 4], obs[j, 5] = y[2], y[3]
        terminated[j] = -math.cos(y[0]) - math.cos(y[1] + y[0]) > 1.0
        reward[j] = 0.0 if terminated[j] else -1.0
        truncated[j] = steps[s] >= max_steps


# The slot kinds whose dynamics are compiled (a collector may run whole episodes of them compiled).
COMPILED_SLOTS = (CartPoleSlots, AcrobotSlots)


def make_slots(env_id: str, n_slots: int):
    """``n_slots`` environments of ``env_id``, stepped the cheapest way available."""
    if env_id == "CartPole-v1":
        return CartPoleSlots(n_slots)
    if env_id == "Acrobot-v1":
        return AcrobotSlots(n_slots)
    return GymSlots(env_id, n_slots)
