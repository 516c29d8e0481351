"""The DeepMind Control Suite as Gymnasium tasks (the ``dmc`` extra): ``gym.make("dm_control/cheetah-run-v0")``.

:class:`DMControlEnv` is a plain Gymnasium ``Env`` around ``dm_control.suite.load``,
so the fast collectors step a suite task as any other Gymnasium task:

- observations: the suite's observation dict flattened into one float64 vector, its
  arrays concatenated in the task's own order (``observation_keys``);
- actions: a float32 ``Box`` with the action spec's bounds (``[-1, 1]`` for every
  suite task here), passed to the physics as given (MuJoCo clamps controls to their
  ranges);
- reward: the suite's, per step;
- episodes: the suite's own 1,000 steps (its time limit over its control step); the
  time limit ends an episode with ``truncated=True``; only a task's own termination
  (none of these tasks has one) would set ``terminated``;
- seeding: ``reset(seed=s)`` seeds the task's random stream as
  ``suite.load(..., task_kwargs={"random": s})`` does, so a seeded episode is the
  suite's own; unseeded resets continue that stream.

State for checkpoints (plain values only, what a weights-only ``torch.load`` accepts):
:meth:`~DMControlEnv.rng_state` / :meth:`~DMControlEnv.set_rng_state` are the task's
random stream (what the next reset draws from); :meth:`~DMControlEnv.episode_state` /
:meth:`~DMControlEnv.set_episode_state` are the episode in progress, kept as the
stream's state at its reset and the actions taken since, and restored by replaying
them (MuJoCo is deterministic), which restores everything the task holds (the
physics, warm starts, targets a task writes into its model) bitwise.

Registration (:func:`register`, run when :mod:`torchrl_delight.study.envs` is
imported) only names the entry point: dm_control is imported when a suite task is
first made, not before, and :func:`describe_task` answers the config check from
:data:`TASKS` without importing it.
"""

from __future__ import annotations

import logging
import os

import gymnasium as gym
import numpy as np

ENTRY_POINT = "torchrl_delight.study.envs.dmc:DMControlEnv"
EPISODE_STEPS = 1000  # every suite task's time limit over its control step
# Gymnasium id -> (domain, task, observation size, action size). The suite's own specs,
# written out so that checking a command line needs no dm_control import
# (tests/test_dmc.py compares them with the suite's).
TASKS = {
    "dm_control/cartpole-swingup-v0": ("cartpole", "swingup", 5, 1),
    "dm_control/cheetah-run-v0": ("cheetah", "run", 17, 6),
    "dm_control/finger-spin-v0": ("finger", "spin", 9, 2),
    "dm_control/hopper-hop-v0": ("hopper", "hop", 15, 4),
    "dm_control/pendulum-swingup-v0": ("pendulum", "swingup", 3, 1),
    "dm_control/reacher-easy-v0": ("reacher", "easy", 6, 2),
    "dm_control/walker-walk-v0": ("walker", "walk", 24, 6),
}


def register() -> None:
    """Register :data:`TASKS` with Gymnasium (by entry-point string: nothing is imported)."""
    for env_id, (domain, task, _, _) in TASKS.items():
        if env_id not in gym.envs.registry:
            gym.register(env_id, entry_point=ENTRY_POINT, kwargs={"domain": domain, "task": task},
                         max_episode_steps=EPISODE_STEPS)


def is_dmc(env_id: str) -> bool:
    """Whether Gymnasium makes ``env_id`` with :class:`DMControlEnv` (the ``dmc`` extra), read from its registry only."""
    spec = gym.envs.registry.get(env_id)
    return spec is not None and spec.entry_point == ENTRY_POINT


def describe_task(env_id: str) -> dict | None:
    """:func:`~torchrl_delight.study.envs.tasks.describe` of a task of :data:`TASKS`, from the table; None for others."""
    if env_id not in TASKS or not is_dmc(env_id):
        return None
    _, _, observation_size, action_size = TASKS[env_id]
    return {
        "observation_size": observation_size,
        "n_actions": None,
        "action_size": action_size,
        "action_low": [-1.0] * action_size,
        "action_high": [1.0] * action_size,
        "max_episode_steps": gym.envs.registry[env_id].max_episode_steps,
    }


class _QuietSuite(logging.Filter):
    """Drops dm_control's own informational log lines (its renderer choice, MuJoCo's version,
    which Hydra's logging would print in every run) and MuJoCo's warnings that an XML compiler
    attribute of a suite model is deprecated (``settotalmass``, on every load: the models are
    dm_control's to update). Everything else absl logs passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING and f"{os.sep}dm_control{os.sep}" in record.pathname:
            return False
        message = record.getMessage()
        return not (message.startswith("compiler attribute") and "is deprecated" in message)


def _suite():
    """dm_control's suite, imported on first use, with no renderer (physics only) unless MUJOCO_GL says otherwise."""
    os.environ.setdefault("MUJOCO_GL", "disable")
    import absl.logging  # first: its logger (which names the calling file) is the one to filter

    absl = logging.getLogger("absl")
    if not any(isinstance(f, _QuietSuite) for f in absl.filters):
        absl.addFilter(_QuietSuite())
    from dm_control import suite

    return suite


def _plain_rng_state(state: tuple) -> dict:
    """A RandomState's ``get_state()`` as plain values."""
    _, key, pos, has_gauss, gauss = state
    return {"key": key.tolist(), "pos": int(pos), "has_gauss": int(has_gauss), "gauss": float(gauss)}


def _set_plain_rng_state(random: np.random.RandomState, state: dict) -> None:
    random.set_state(("MT19937", np.asarray(state["key"], dtype=np.uint32), int(state["pos"]),
                      int(state["has_gauss"]), float(state["gauss"])))


class DMControlEnv(gym.Env):
    """One DeepMind Control Suite task (``suite.load(domain, task)``) as a Gymnasium ``Env``."""

    metadata = {"render_modes": []}

    def __init__(self, domain: str, task: str):
        self._env = _suite().load(domain, task)
        self._random = self._env.task.random  # the task's RandomState: start states, targets
        spec = self._env.observation_spec()
        self.observation_keys = tuple(spec)
        sizes = [int(np.prod(spec[key].shape)) for key in self.observation_keys]
        offsets = np.cumsum([0, *sizes]).tolist()
        self._slices = [(key, slice(offsets[i], offsets[i + 1])) for i, key in enumerate(self.observation_keys)]
        self._observation_size = offsets[-1]
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self._observation_size,), np.float64)
        action = self._env.action_spec()
        self.action_space = gym.spaces.Box(
            action.minimum.astype(np.float32).reshape(action.shape), action.maximum.astype(np.float32).reshape(action.shape),
            action.shape, np.float32,
        )
        limit = self._env._step_limit  # the suite's time limit over its control step (1,000 for these tasks)
        self.step_limit = int(round(limit)) if np.isfinite(limit) else None
        self._actions = np.zeros((self.step_limit or 1000, *action.shape), dtype=np.float32)
        self._steps = 0
        self._over = True
        self._start_state: tuple | None = None  # the task's stream at the episode's reset (RandomState.get_state)

    def _observation(self, observation) -> np.ndarray:
        out = np.empty(self._observation_size)
        for key, where in self._slices:
            out[where] = observation[key]
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._random.seed(seed)  # as RandomState(seed): what suite.load(..., random=seed) starts from
        self._start_state = self._random.get_state()
        return self._begin(), {}

    def _begin(self) -> np.ndarray:
        self._steps, self._over = 0, False
        return self._observation(self._env.reset().observation)

    def step(self, action):
        if self._over:
            raise RuntimeError("step() after the episode ended: call reset() first")
        steps = self._steps
        if steps == len(self._actions):  # only a task without a time limit gets this far
            self._actions = np.concatenate([self._actions, np.zeros_like(self._actions)])
        self._actions[steps] = action
        timestep = self._env.step(action)
        self._steps = steps + 1
        terminated = truncated = False
        if timestep.last():
            self._over = True
            truncated = self.step_limit is not None and self._steps >= self.step_limit
            terminated = not truncated
        return self._observation(timestep.observation), float(timestep.reward), terminated, truncated, {}

    @property
    def physics(self):
        """dm_control's ``Physics`` of the task (read it; writing to it leaves :meth:`episode_state` behind)."""
        return self._env.physics

    def rng_state(self) -> dict:
        """The task's random stream (what the next reset draws from), as plain values."""
        return _plain_rng_state(self._random.get_state())

    def set_rng_state(self, state: dict) -> None:
        _set_plain_rng_state(self._random, state)

    def episode_state(self) -> dict | None:
        """The episode in progress as plain values (None if none is): the random stream at its
        reset and its actions so far; :meth:`set_episode_state` restores it by replaying them."""
        if self._start_state is None or self._over:
            return None
        return {"start": _plain_rng_state(self._start_state), "actions": self._actions[: self._steps].tolist()}

    def set_episode_state(self, state: dict) -> np.ndarray:
        """Continue the episode ``state`` holds (from :meth:`episode_state`); returns its current observation.

        The random stream ends as it was when the state was taken (the reset's and any
        later draws are replayed)."""
        _set_plain_rng_state(self._random, state["start"])
        self._start_state = self._random.get_state()
        observation = self._begin()
        for action in np.asarray(state["actions"], dtype=np.float32).reshape(-1, *self.action_space.shape):
            observation, _, terminated, truncated, _ = self.step(action)
            if terminated or truncated:
                raise ValueError("the episode state holds an episode that has ended")
        return observation

    def close(self) -> None:
        self._env.close()


__all__ = ["DMControlEnv", "EPISODE_STEPS", "TASKS", "describe_task", "is_dmc", "register"]
