"""Whole-episode collection for the policy-gradient loop, as TorchRL-layout batches.

:class:`FastEpisodeCollector` steps plain Gymnasium environments, calls the policy's
``nn.Module`` once per step (batched over environments) with no distribution objects,
and builds one TensorDict per batch of episodes instead of one per step.
:class:`TorchRLEpisodeCollector` uses TorchRL's ``Collector`` and gives batches with
the same keys and meaning.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

from torchrl_delight.study.collectors.common import EpisodeStats, episode_stats, seeded_torchrl_env
from torchrl_delight.study.envs import shaped_reward
from torchrl_delight.study.envs.slots import make_slots
from torchrl_delight.study.replay import nested_tensordict

# Seeds of the environments of one run: env i starts from seed + ENV_SEED_STRIDE * i.
ENV_SEED_STRIDE = 10_000


class FastEpisodeCollector:
    """Runs each member's ``n_envs`` Gymnasium environments to the end of one episode each.

    A population's members (one per seed) are stepped side by side: one policy call
    per step for all of them (``logits`` maps ``[K, n_envs, obs]`` to
    ``[K, n_envs, actions]``, as :class:`~torchrl_delight.study.modules.StackedMLP`
    does), one Gymnasium environment step per live episode. Each member draws its
    actions from its own random stream (seeded by its seed) and its environments from
    their own seeds, so a member's episodes do not depend on its neighbours.

    :meth:`collect` returns a ``[K, T]`` batch in TorchRL's layout, each member's
    episodes concatenated along time (``traj_format="cat"``) and padded to the
    longest member's: ``observation``, ``action``, ``done``/``terminated``/``truncated``
    and ``("next", ...)`` with ``observation``, ``reward`` (shaped), ``true_reward``,
    ``done``, ``terminated``, ``truncated``, plus ``("collector", "traj_ids")`` and
    ``("collector", "mask")`` (false on padding, which TorchRL's losses skip).
    Actions are sampled from ``softmax(logits)``, or its argmax if ``deterministic``.
    """

    def __init__(
        self,
        env_id: str,
        logits: nn.Module,
        seeds: list[int],
        n_envs: int = 1,
        reward_shaping: str = "none",
        deterministic: bool = False,
    ):
        self.deterministic = deterministic
        self.n_envs = n_envs
        self.envs = make_slots(env_id, len(seeds) * n_envs)  # member k's environment i is slot k * n_envs + i
        self.logits = logits
        self.reward_shaping = reward_shaping
        self._reset_seeds = [[seed + ENV_SEED_STRIDE * i for i in range(n_envs)] for seed in seeds]
        self._action_rngs = [np.random.default_rng(seed) for seed in seeds]
        self._episodes_started = [0] * len(seeds)
        max_steps = self.envs.max_episode_steps or 100_000
        shape = (len(seeds), n_envs, max_steps)
        self._obs = np.zeros((*shape[:2], max_steps + 1, self.envs.observation_size), dtype=np.float32)
        self._action = np.zeros(shape, dtype=np.int64)
        self._reward = np.zeros(shape, dtype=np.float32)
        self._true_reward = np.zeros(shape, dtype=np.float32)
        self._terminated = np.zeros(shape, dtype=np.bool_)
        self._truncated = np.zeros(shape, dtype=np.bool_)

    @property
    def members(self) -> int:
        return len(self._reset_seeds)

    def collect(self, counts: list[int]) -> tuple[TensorDictBase, list[list[EpisodeStats]]]:
        """``counts[k]`` episodes of member ``k`` (0: it sits this batch out), and each member's episode stats."""
        counts = [_episode_count(n, self.n_envs, allow_zero=True) for n in counts]
        if len(counts) != self.members:
            raise ValueError(f"counts must give one number per member ({self.members}), got {len(counts)}")
        n_envs = self.n_envs
        for k, n in enumerate(counts):
            first = self._episodes_started[k] == 0 and n > 0
            for i in range(n):
                self._obs[k, i, 0] = self.envs.reset(k * n_envs + i, seed=self._reset_seeds[k][i] if first else None)
            if first:  # the environments this batch leaves idle are seeded too, for the batches after it
                for i in range(n, n_envs):
                    self.envs.reset(k * n_envs + i, seed=self._reset_seeds[k][i])
        lengths = np.zeros((self.members, n_envs), dtype=np.int64)
        # The live episodes, as (member, environment) index arrays, in member then environment order.
        live_k = np.array([k for k, n in enumerate(counts) for _ in range(n)], dtype=np.int64)
        live_i = np.array([i for n in counts for i in range(n)], dtype=np.int64)
        members, slots = np.arange(self.members)[:, None], np.arange(n_envs)[None, :]
        shaping = self.reward_shaping
        while len(live_k):
            current = torch.from_numpy(self._obs[members, slots, lengths])
            actions = self._actions(current, live_k, live_i)
            obs, reward, terminated, truncated = self.envs.step(live_k * n_envs + live_i, actions)
            t = lengths[live_k, live_i]
            self._obs[live_k, live_i, t + 1] = obs
            self._action[live_k, live_i, t] = actions
            self._true_reward[live_k, live_i, t] = reward
            self._reward[live_k, live_i, t] = reward if shaping == "none" else shaped_reward(shaping, reward, obs, terminated)
            self._terminated[live_k, live_i, t] = terminated
            self._truncated[live_k, live_i, t] = truncated
            lengths[live_k, live_i] = t + 1
            going_on = ~(terminated | truncated)
            live_k, live_i = live_k[going_on], live_i[going_on]
        batch = self._as_tensordict(counts, lengths)
        stats = [
            [EpisodeStats(float(self._true_reward[k, i, :n].sum()), float(self._reward[k, i, :n].sum()), int(n))
             for i, n in enumerate(lengths[k, : counts[k]])]
            for k in range(self.members)
        ]
        for k, n in enumerate(counts):
            self._episodes_started[k] += n
        return batch, stats

    def _actions(self, observation: torch.Tensor, live_k: np.ndarray, live_i: np.ndarray) -> np.ndarray:
        """The live episodes' actions, from one policy call; member k's draws come from its own stream."""
        with torch.no_grad():
            logits = self.logits(observation)
            if self.deterministic:
                return logits.argmax(-1).numpy()[live_k, live_i]
            cumulative = logits.softmax(-1).cumsum(-1).numpy()[live_k, live_i]
        # One draw per live episode, member k's from its stream in environment order.
        uniform = np.array([self._action_rngs[k].random() for k in live_k.tolist()], dtype=np.float32)
        # Inverse-CDF sampling: the first action whose cumulative probability exceeds u.
        index = (cumulative < uniform[:, None]).sum(-1)
        return np.minimum(index, cumulative.shape[-1] - 1)

    def _as_tensordict(self, counts: list[int], lengths: np.ndarray) -> TensorDictBase:
        horizon = max(max(int(lengths[k, :n].sum()) for k, n in enumerate(counts)), 1)
        K = self.members
        obs_size = self._obs.shape[-1]
        observation = np.zeros((K, horizon, obs_size), dtype=np.float32)
        next_observation = np.zeros_like(observation)
        action = np.zeros((K, horizon), dtype=np.int64)
        reward = np.zeros((K, horizon, 1), dtype=np.float32)
        true_reward = np.zeros_like(reward)
        terminated = np.ones((K, horizon, 1), dtype=np.bool_)  # padding: a terminal step, masked out
        truncated = np.zeros((K, horizon, 1), dtype=np.bool_)
        mask = np.zeros((K, horizon), dtype=np.bool_)
        traj_ids = np.full((K, horizon), -1, dtype=np.int64)
        for k, n in enumerate(counts):
            start = 0
            for i in range(n):
                length = int(lengths[k, i])
                span = slice(start, start + length)
                observation[k, span] = self._obs[k, i, :length]
                next_observation[k, span] = self._obs[k, i, 1 : length + 1]
                action[k, span] = self._action[k, i, :length]
                reward[k, span, 0] = self._reward[k, i, :length]
                true_reward[k, span, 0] = self._true_reward[k, i, :length]
                terminated[k, span, 0] = self._terminated[k, i, :length]
                truncated[k, span, 0] = self._truncated[k, i, :length]
                mask[k, span] = True
                traj_ids[k, span] = self._episodes_started[k] + i
                start += length
        terminated_t, truncated_t = torch.from_numpy(terminated), torch.from_numpy(truncated)
        not_done = torch.zeros(K, horizon, 1, dtype=torch.bool)
        return nested_tensordict(
            {
                ("observation",): torch.from_numpy(observation),
                ("action",): torch.from_numpy(action),
                ("done",): not_done,
                ("terminated",): not_done.clone(),
                ("truncated",): not_done.clone(),
                ("next", "observation"): torch.from_numpy(next_observation),
                ("next", "reward"): torch.from_numpy(reward),
                ("next", "true_reward"): torch.from_numpy(true_reward),
                ("next", "done"): terminated_t | truncated_t,
                ("next", "terminated"): terminated_t,
                ("next", "truncated"): truncated_t,
                ("collector", "traj_ids"): torch.from_numpy(traj_ids),
                ("collector", "mask"): torch.from_numpy(mask),
            },
            (K, horizon),
        )

    def member_state(self, k: int) -> dict:
        slots = range(k * self.n_envs, (k + 1) * self.n_envs)
        return {
            "episodes_started": self._episodes_started[k],
            "env_rng": [self.envs.rng_state(slot) for slot in slots],
            "action_rng": self._action_rngs[k].bit_generator.state,
        }

    def load_member_state(self, k: int, state: dict) -> None:
        self._episodes_started[k] = state["episodes_started"]
        for slot, rng in zip(range(k * self.n_envs, (k + 1) * self.n_envs), state["env_rng"]):
            self.envs.set_rng_state(slot, rng)
        self._action_rngs[k].bit_generator.state = state["action_rng"]

    def close(self) -> None:
        self.envs.close()


def _episode_count(n_episodes: int | None, most: int, allow_zero: bool = False) -> int:
    if n_episodes is None:
        return most
    least = 0 if allow_zero else 1
    if not least <= n_episodes <= most:
        raise ValueError(f"n_episodes must be between {least} and {most} (the collector's n_envs), got {n_episodes}")
    return n_episodes


class TorchRLEpisodeCollector:
    """TorchRL's ``Collector`` (``trajs_per_batch``, ``traj_format="cat"``) over ``GymEnv``, for one member.

    Same keys and meaning as :class:`FastEpisodeCollector`'s batches (a population
    of one: ``[1, T]``), plus the policy's own outputs (``logits``,
    ``action_log_prob``). ``n_envs`` episodes are collected one after another from one
    environment; actions are drawn from torch's global random stream.
    """

    def __init__(
        self,
        env_id: str,
        actor,
        n_envs: int = 1,
        reward_shaping: str = "none",
        seed: int = 0,
        deterministic: bool = False,
    ):
        self._collector = Collector(
            seeded_torchrl_env(env_id, reward_shaping, seed),
            actor,
            exploration_type=ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM,
            frames_per_batch=1,
            trajs_per_batch=n_envs,
            traj_format="cat",
            total_frames=-1,
            auto_register_policy_transforms=False,
        )
        self._batches = iter(self._collector)
        self.n_envs = n_envs

    members = 1

    def collect(self, counts: list[int]) -> tuple[TensorDictBase, list[list[EpisodeStats]]]:
        """The next ``n_envs`` episodes, or the first ``counts[0]`` of them (the rest are dropped)."""
        (n,) = counts
        n = _episode_count(n, self.n_envs)
        batch = next(self._batches)
        if n < self.n_envs:
            _, lengths = torch.unique_consecutive(batch.get(("collector", "traj_ids")), return_counts=True)
            batch = batch[: int(lengths[:n].sum())]
        batch.set(("collector", "mask"), torch.ones(batch.shape, dtype=torch.bool))
        return batch.unsqueeze(0), [episode_stats(batch)]

    def member_state(self, k: int) -> dict:
        return {}

    def load_member_state(self, k: int, state: dict) -> None:
        """TorchRL's collector keeps its own environment state; a resumed run restarts it."""

    def close(self) -> None:
        self._collector.shutdown()
