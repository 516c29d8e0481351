"""Transition-by-transition collection for the DQN loop: epsilon-greedy acting into replay buffers.

A population's members act and step side by side, one transition each per call; a
solo run is a population of one.
"""

from __future__ import annotations

import random
from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector

from torchrl_delight.study.collectors.common import EpisodeStats, seeded_torchrl_env
from torchrl_delight.study.envs import shaped_reward
from torchrl_delight.study.envs.slots import make_slots


class EpsilonGreedy:
    """Each member's ``argmax_a Q_k(s, a)``, or a uniform random action with probability ``epsilon[k]``.

    ``q_values`` maps a ``[K, N, obs]`` NumPy array to ``[K, N, actions]`` Q-values (a
    :class:`~torchrl_delight.study.modules.StackedMLP`'s ``acting_forward()``); it is
    called once per call, and only when some member exploits. Member k draws from its own Python ``random``
    stream (seeded by its seed, saved in its checkpoint): a draw there costs a tenth
    of a torch one. Set ``epsilon[k]`` from the schedule before each of k's episodes.
    """

    def __init__(self, q_values: Callable[[np.ndarray], np.ndarray], n_actions: int, seeds: list[int] = (0,)):
        self.q_values = q_values
        self.n_actions = n_actions
        self.epsilon = [1.0] * len(seeds)
        self._rngs = [random.Random(int(seed)) for seed in seeds]

    def __call__(self, observation: np.ndarray, active: list[bool] | None = None) -> list[int | None]:
        """Actions for ``[K, obs]`` observations (a NumPy array); None for the members not ``active``."""
        actions: list[int | None] = [None] * len(self._rngs)
        greedy = []
        for k, rng in enumerate(self._rngs):
            if active is not None and not active[k]:
                continue
            if rng.random() < self.epsilon[k]:
                actions[k] = rng.randrange(self.n_actions)
            else:
                greedy.append(k)
        if greedy:
            best = self.q_values(observation[:, None, :])[:, 0].argmax(-1).tolist()
            for k in greedy:
                actions[k] = best[k]
        return actions

    def member_state(self, k: int) -> dict:
        return {"rng": self._rngs[k].getstate()}

    def load_member_state(self, k: int, state: dict) -> None:
        self._rngs[k].setstate(state["rng"])


class EpsilonGreedyModule(TensorDictModuleBase):
    """A one-member :class:`EpsilonGreedy` as a TensorDict policy, for TorchRL's ``Collector``."""

    def __init__(self, policy: EpsilonGreedy):
        super().__init__()
        self.policy = policy
        self.in_keys, self.out_keys = ["observation"], ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        observation = tensordict.get("observation").numpy()
        if observation.ndim == 1:
            action = torch.tensor(self.policy(observation[None])[0])
        else:
            action = torch.tensor([self.policy(row[None])[0] for row in observation])
        tensordict.set("action", action)
        return tensordict


class FastTransitionRunner:
    """Steps each member's environment one transition per call, writing to the member's replay.

    The environments are :func:`~torchrl_delight.study.envs.slots.make_slots`' slots,
    one per member: member k's starts from ``reset(seed=seeds[k])`` and then continues
    its own random stream, so its episodes do not depend on its neighbours.
    """

    def __init__(self, env_id: str, reward_shaping: str = "none", seeds: list[int] = (0,)):
        self.envs = make_slots(env_id, len(seeds))
        self.reward_shaping = reward_shaping
        self._seeds = [int(seed) for seed in seeds]
        self._episodes_started = [0] * len(seeds)
        self._in_episode = [False] * len(seeds)
        self._returns = np.zeros((len(seeds), 2))  # true and shaped return of the episode so far
        self._lengths = np.zeros(len(seeds), dtype=np.int64)
        self._obs = np.zeros((len(seeds), self.envs.observation_size), dtype=np.float32)

    @property
    def members(self) -> int:
        return len(self._seeds)

    def step(self, policy: EpsilonGreedy, replay, active: list[bool]) -> list[EpisodeStats | None]:
        """One transition for every active member; returns the stats of the episodes that ended."""
        for k, started in enumerate(self._episodes_started):
            if active[k] and not self._in_episode[k]:
                self._obs[k] = self.envs.reset(k, seed=self._seeds[k] if started == 0 else None)
                self._episodes_started[k] += 1
                self._in_episode[k] = True
                self._returns[k], self._lengths[k] = 0.0, 0
        actions = policy(self._obs, active)
        stepping = np.flatnonzero(active)
        chosen = np.array([actions[k] for k in stepping.tolist()], dtype=np.int64)
        next_obs, rewards, terminated, truncated = self.envs.step(stepping, chosen)
        learned = shaped_reward(self.reward_shaping, rewards, next_obs, terminated)
        # Every stepping member's transition at once: one write per field.
        replay.add_steps(stepping, self._obs[stepping], chosen, learned, next_obs, terminated, truncated)
        self._returns[stepping, 0] += rewards
        self._returns[stepping, 1] += learned
        self._lengths[stepping] += 1
        done = terminated | truncated
        going = ~done
        self._obs[stepping[going]] = next_obs[going]
        ended: list[EpisodeStats | None] = [None] * self.members
        for k in stepping[done].tolist():
            ended[k] = EpisodeStats(float(self._returns[k, 0]), float(self._returns[k, 1]), int(self._lengths[k]))
            self._in_episode[k] = False
        return ended

    def member_state(self, k: int) -> dict:
        """Taken between member k's episodes (its checkpoints are written there)."""
        return {"episodes_started": self._episodes_started[k], "env_rng": self.envs.rng_state(k)}

    def load_member_state(self, k: int, state: dict) -> None:
        self._episodes_started[k] = state["episodes_started"]
        self._in_episode[k] = False
        self.envs.set_rng_state(k, state["env_rng"])

    def close(self) -> None:
        self.envs.close()


class TorchRLTransitionRunner:
    """TorchRL's ``Collector`` (one frame per batch) feeding a solo run's replay, a transition per call."""

    members = 1

    def __init__(self, env_id: str, policy: EpsilonGreedy, reward_shaping: str = "none", seed: int = 0):
        self._collector = Collector(
            seeded_torchrl_env(env_id, reward_shaping, seed),
            EpsilonGreedyModule(policy),
            frames_per_batch=1,
            total_frames=-1,
            auto_register_policy_transforms=False,
        )
        self._frames = iter(self._collector)
        self._returns = [0.0, 0.0, 0]

    def step(self, policy: EpsilonGreedy, replay, active: list[bool]) -> list[EpisodeStats | None]:
        frame = next(self._frames)
        replay.extend(frame)
        sums = self._returns
        sums[0] += float(frame["next", "true_reward"].sum())
        sums[1] += float(frame["next", "reward"].sum())
        sums[2] += 1
        if not bool(frame["next", "done"].any()):
            return [None]
        self._returns = [0.0, 0.0, 0]
        return [EpisodeStats(*sums)]

    def member_state(self, k: int) -> dict:
        return {}

    def load_member_state(self, k: int, state: dict) -> None:
        """TorchRL's collector keeps its own environment state; a resumed run restarts it."""

    def close(self) -> None:
        self._collector.shutdown()
