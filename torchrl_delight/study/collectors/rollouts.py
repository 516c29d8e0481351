"""Fixed-length rollouts for PPO: every member steps its own environment the same number
of steps, episodes continuing across rollouts, as TorchRL batches.

Unlike whole-episode collection (:mod:`~torchrl_delight.study.collectors.episodes`),
no member waits for another's episode to end: a rollout is ``steps`` steps of every
member in lockstep, an environment that finishes an episode is reset on the next step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDictBase

from torchrl_delight.study.collectors.actions import CategoricalActions, TanhNormalActions
from torchrl_delight.study.collectors.common import EpisodeStats
from torchrl_delight.study.collectors.episodes import MemberDraws
from torchrl_delight.study.envs.slots import make_slots
from torchrl_delight.study.replay import nested_tensordict


class RolloutCollector:
    """``steps``-step rollouts of one environment per member (member k's seeded by ``seeds[k]``).

    :meth:`collect` returns a ``[K, steps]`` batch in TorchRL's layout
    (``observation``, ``action``, ``("next", ...)`` with ``observation``, ``reward``,
    ``done``, ``terminated``, ``truncated``) and each member's episodes that ended in
    it. ``policy`` and ``actions`` are as for
    :class:`~torchrl_delight.study.collectors.episodes.FastEpisodeCollector`; each
    member draws from its own stream.

    A checkpoint (:meth:`member_state`) keeps a member's environment and draw streams
    and its step count, not the episode in progress: a resumed member starts a fresh
    episode there.
    """

    def __init__(
        self,
        env_id: str,
        policy: Callable[[np.ndarray], object],
        seeds: list[int],
        steps: int,
        actions: CategoricalActions | TanhNormalActions | None = None,
    ):
        self.envs = make_slots(env_id, len(seeds))
        self.policy, self.steps = policy, steps
        self.sampler = CategoricalActions() if actions is None else actions
        self._draws = MemberDraws(seeds, kind=self.sampler.draw_kind)
        self._seeds = list(seeds)
        K = len(seeds)
        self._obs = np.zeros((steps, K, self.envs.observation_size), dtype=np.float32)
        self._next_obs = np.zeros_like(self._obs)  # differs from the next step's where an episode ended
        self._action = self.sampler.storage(steps, K)
        self._reward = np.zeros((steps, K), dtype=np.float32)
        self._terminated = np.zeros((steps, K), dtype=np.bool_)
        self._truncated = np.zeros((steps, K), dtype=np.bool_)
        self._current = np.zeros((K, self.envs.observation_size), dtype=np.float32)
        self._needs_reset = np.ones(K, dtype=np.bool_)
        self._first_reset = np.ones(K, dtype=np.bool_)
        self._episode_return = np.zeros(K, dtype=np.float64)
        self._episode_length = np.zeros(K, dtype=np.int64)
        self.steps_taken = [0] * K  # per member, over all rollouts (a PPO run's budget counts these)

    @property
    def members(self) -> int:
        return len(self._seeds)

    def collect(self) -> tuple[TensorDictBase, list[list[EpisodeStats]]]:
        K, everyone = self.members, np.arange(self.members)
        finished: list[list[EpisodeStats]] = [[] for _ in range(K)]
        per_action = self.sampler.draws_per_action
        draw_members = np.repeat(everyone, per_action) if per_action > 1 else everyone
        with torch.no_grad():
            for t in range(self.steps):
                for k in np.flatnonzero(self._needs_reset):
                    self._current[k] = self.envs.reset(int(k), seed=self._seeds[k] if self._first_reset[k] else None)
                    self._first_reset[k] = self._needs_reset[k] = False
                self._obs[t] = self._current
                output = self.policy(self._current.reshape(K, 1, -1))
                actions = self.sampler(output, everyone, self._draws.take(draw_members, per_action))
                obs, reward, terminated, truncated = self.envs.step(everyone, actions)
                self._action[t], self._reward[t] = actions, reward
                self._terminated[t], self._truncated[t] = terminated, truncated
                self._next_obs[t] = obs
                self._current = obs
                self._episode_return += reward
                self._episode_length += 1
                for k in np.flatnonzero(terminated | truncated):
                    finished[k].append(EpisodeStats(float(self._episode_return[k]), float(self._episode_return[k]), int(self._episode_length[k])))
                    self._episode_return[k], self._episode_length[k] = 0.0, 0
                    self._needs_reset[k] = True
        for k in range(K):
            self.steps_taken[k] += self.steps
        return self._as_tensordict(), finished

    def _as_tensordict(self) -> TensorDictBase:
        def member_major(array):
            return torch.from_numpy(np.ascontiguousarray(np.swapaxes(array, 0, 1)))

        terminated = member_major(self._terminated[..., None])
        truncated = member_major(self._truncated[..., None])
        not_done = torch.zeros_like(terminated)
        return nested_tensordict(
            {
                ("observation",): member_major(self._obs),
                ("action",): member_major(self._action),
                ("done",): not_done,
                ("terminated",): not_done.clone(),
                ("truncated",): not_done.clone(),
                ("next", "observation"): member_major(self._next_obs),
                ("next", "reward"): member_major(self._reward[..., None]),
                ("next", "done"): terminated | truncated,
                ("next", "terminated"): terminated,
                ("next", "truncated"): truncated,
            },
            (self.members, self.steps),
        )

    def member_state(self, k: int) -> dict:
        return {"env_rng": self.envs.rng_state(k), "action_draws": self._draws.member_state(k),
                "steps_taken": self.steps_taken[k], "started": not self._first_reset[k]}

    def load_member_state(self, k: int, state: dict) -> None:
        self.envs.set_rng_state(k, state["env_rng"])
        self._draws.load_member_state(k, state["action_draws"])
        self.steps_taken[k] = state["steps_taken"]
        self._first_reset[k] = not state["started"]
        self._needs_reset[k] = True  # the episode in progress at the checkpoint is not resumed
        self._episode_return[k], self._episode_length[k] = 0.0, 0

    def close(self) -> None:
        self.envs.close()
