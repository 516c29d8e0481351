"""Transition-by-transition collection for the DQN loop: epsilon-greedy acting into a replay buffer."""

from __future__ import annotations

import random

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.collectors import Collector

from torchrl_delight.study.collectors.common import EpisodeStats, seeded_torchrl_env
from torchrl_delight.study.envs import env_rng_state, make_gym_env, set_env_rng_state, shaped_reward


class EpsilonGreedy:
    """``argmax_a Q(s, a)``, or a uniform random action with probability ``epsilon``.

    Draws from Python's ``random`` (seeded by the run, saved in checkpoints): a
    draw there costs a tenth of a torch one. Set ``epsilon`` from the schedule
    before each episode.
    """

    def __init__(self, q_values: nn.Module, n_actions: int, epsilon: float = 1.0):
        self.q_values = q_values
        self.n_actions = n_actions
        self.epsilon = epsilon

    def __call__(self, observation: torch.Tensor) -> int:
        if random.random() < self.epsilon:
            return random.randrange(self.n_actions)
        with torch.no_grad():
            return int(self.q_values(observation).argmax())


class EpsilonGreedyModule(TensorDictModuleBase):
    """:class:`EpsilonGreedy` as a TensorDict policy, for TorchRL's ``Collector``."""

    def __init__(self, policy: EpsilonGreedy):
        super().__init__()
        self.policy = policy
        self.in_keys, self.out_keys = ["observation"], ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        observation = tensordict.get("observation")
        if observation.ndim == 1:
            action = torch.tensor(self.policy(observation))
        else:
            action = torch.tensor([self.policy(row) for row in observation])
        tensordict.set("action", action)
        return tensordict


class FastTransitionRunner:
    """Steps one Gymnasium environment through an episode, writing each transition to a buffer."""

    def __init__(self, env_id: str, reward_shaping: str = "none", seed: int = 0):
        self.env = make_gym_env(env_id)
        self.reward_shaping = reward_shaping
        self._seed = seed
        self._episodes_started = 0

    def run_episode(self, policy: EpsilonGreedy, buffer, after_step) -> EpisodeStats:
        obs, _ = self.env.reset(seed=self._seed if self._episodes_started == 0 else None)
        obs = obs.astype(np.float32, copy=False)
        self._episodes_started += 1
        shaping = self.reward_shaping
        true_return = shaped_return = 0.0
        length = 0
        while True:
            action = policy(torch.from_numpy(obs))
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            next_obs = next_obs.astype(np.float32, copy=False)
            learned = reward if shaping == "none" else float(shaped_reward(shaping, reward, next_obs, terminated))
            buffer.add(obs, action, learned, next_obs, terminated, truncated)
            true_return += float(reward)
            shaped_return += learned
            length += 1
            after_step()
            if terminated or truncated:
                return EpisodeStats(true_return, shaped_return, length)
            obs = next_obs

    def state_dict(self) -> dict:
        return {"episodes_started": self._episodes_started, "env_rng": env_rng_state(self.env)}

    def load_state_dict(self, state: dict) -> None:
        self._episodes_started = state["episodes_started"]
        self.env.reset(seed=0)
        set_env_rng_state(self.env, state["env_rng"])

    def close(self) -> None:
        self.env.close()


class TorchRLTransitionRunner:
    """TorchRL's ``Collector`` (one frame per batch) feeding the buffer, episode by episode."""

    def __init__(self, env_id: str, policy: EpsilonGreedy, reward_shaping: str = "none", seed: int = 0):
        self._collector = Collector(
            seeded_torchrl_env(env_id, reward_shaping, seed),
            EpsilonGreedyModule(policy),
            frames_per_batch=1,
            total_frames=-1,
            auto_register_policy_transforms=False,
        )
        self._frames = iter(self._collector)

    def run_episode(self, policy: EpsilonGreedy, buffer, after_step) -> EpisodeStats:
        true_return = shaped_return = 0.0
        length = 0
        while True:
            frame = next(self._frames)
            buffer.extend(frame)
            true_return += float(frame["next", "true_reward"].sum())
            shaped_return += float(frame["next", "reward"].sum())
            length += 1
            after_step()
            if bool(frame["next", "done"].any()):
                return EpisodeStats(true_return, shaped_return, length)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        """TorchRL's collector keeps its own environment state; a resumed run restarts it."""

    def close(self) -> None:
        self._collector.shutdown()
