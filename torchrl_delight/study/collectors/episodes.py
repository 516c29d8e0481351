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

from torchrl_delight.study.collectors.common import seeded_torchrl_env
from torchrl_delight.study.envs import env_rng_state, make_gym_env, set_env_rng_state, shaped_reward
from torchrl_delight.study.replay import nested_tensordict

# Seeds of the environments of one run: env i starts from seed + ENV_SEED_STRIDE * i.
ENV_SEED_STRIDE = 10_000


class FastEpisodeCollector:
    """Runs ``n_envs`` Gymnasium environments to the end of one episode each.

    Returns the episodes concatenated along time (TorchRL's ``traj_format="cat"``
    layout): ``observation``, ``action``, ``done``/``terminated``/``truncated`` and
    ``("next", ...)`` with ``observation``, ``reward`` (shaped), ``true_reward``,
    ``done``, ``terminated``, ``truncated``, plus ``("collector", "traj_ids")``.
    Actions are sampled from ``softmax(logits)``, or its argmax if ``deterministic``.
    """

    def __init__(
        self,
        env_id: str,
        logits: nn.Module,
        n_envs: int = 1,
        reward_shaping: str = "none",
        seed: int = 0,
        deterministic: bool = False,
    ):
        self.deterministic = deterministic
        self.envs = [make_gym_env(env_id) for _ in range(n_envs)]
        self.logits = logits
        self.reward_shaping = reward_shaping
        self._reset_seeds = [seed + ENV_SEED_STRIDE * i for i in range(n_envs)]
        self._episodes_started = 0
        max_steps = self.envs[0].spec.max_episode_steps or 100_000
        obs_size = int(np.prod(self.envs[0].observation_space.shape))
        self._obs = np.zeros((n_envs, max_steps + 1, obs_size), dtype=np.float32)
        self._action = np.zeros((n_envs, max_steps), dtype=np.int64)
        self._reward = np.zeros((n_envs, max_steps), dtype=np.float32)
        self._true_reward = np.zeros((n_envs, max_steps), dtype=np.float32)
        self._terminated = np.zeros((n_envs, max_steps), dtype=np.bool_)
        self._truncated = np.zeros((n_envs, max_steps), dtype=np.bool_)

    def collect(self, n_episodes: int | None = None) -> TensorDictBase:
        """One episode from each of the first ``n_episodes`` environments (all of them by default)."""
        n = _episode_count(n_episodes, len(self.envs))
        first = self._episodes_started == 0
        for i, env in enumerate(self.envs[:n]):
            self._obs[i, 0] = env.reset(seed=self._reset_seeds[i] if first else None)[0]
        if first:  # the environments this batch leaves idle are seeded too, for the batches after it
            for env, seed in zip(self.envs[n:], self._reset_seeds[n:]):
                env.reset(seed=seed)
        lengths = np.zeros(n, dtype=np.int64)
        alive = list(range(n))
        deterministic = self.deterministic
        shaping = self.reward_shaping
        while alive:
            current = torch.from_numpy(self._obs[alive, lengths[alive]])
            with torch.no_grad():
                logits = self.logits(current)
                if deterministic:
                    actions = logits.argmax(-1)
                else:
                    actions = torch.multinomial(logits.softmax(-1), 1).squeeze(-1)
            still_alive = []
            for i, action in zip(alive, actions.tolist()):
                t = lengths[i]
                obs, reward, terminated, truncated, _ = self.envs[i].step(action)
                self._obs[i, t + 1] = obs
                self._action[i, t] = action
                self._true_reward[i, t] = reward
                self._reward[i, t] = reward if shaping == "none" else shaped_reward(shaping, reward, obs, terminated)
                self._terminated[i, t] = terminated
                self._truncated[i, t] = truncated
                lengths[i] = t + 1
                if not (terminated or truncated):
                    still_alive.append(i)
            alive = still_alive
        batch = self._as_tensordict(lengths)
        self._episodes_started += n
        return batch

    def _as_tensordict(self, lengths: np.ndarray) -> TensorDictBase:
        spans = [(i, int(t)) for i, t in enumerate(lengths)]
        cat = lambda array, shift=0: torch.from_numpy(  # noqa: E731
            np.concatenate([array[i, shift : shift + t] for i, t in spans])
        )
        terminated, truncated = cat(self._terminated).unsqueeze(-1), cat(self._truncated).unsqueeze(-1)
        total = int(lengths.sum())
        not_done = torch.zeros(total, 1, dtype=torch.bool)
        traj_ids = torch.from_numpy(
            np.concatenate([np.full(t, self._episodes_started + i) for i, t in spans])
        )
        return nested_tensordict(
            {
                ("observation",): cat(self._obs),
                ("action",): cat(self._action),
                ("done",): not_done,
                ("terminated",): not_done.clone(),
                ("truncated",): not_done.clone(),
                ("next", "observation"): cat(self._obs, shift=1),
                ("next", "reward"): cat(self._reward).unsqueeze(-1),
                ("next", "true_reward"): cat(self._true_reward).unsqueeze(-1),
                ("next", "done"): terminated | truncated,
                ("next", "terminated"): terminated,
                ("next", "truncated"): truncated,
                ("collector", "traj_ids"): traj_ids,
            },
            total,
        )

    def state_dict(self) -> dict:
        return {"episodes_started": self._episodes_started, "env_rng": [env_rng_state(e) for e in self.envs]}

    def load_state_dict(self, state: dict) -> None:
        self._episodes_started = state["episodes_started"]
        for env, rng in zip(self.envs, state["env_rng"]):
            env.reset(seed=0)  # creates the RNG, then it is overwritten
            set_env_rng_state(env, rng)

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _episode_count(n_episodes: int | None, most: int) -> int:
    if n_episodes is None:
        return most
    if not 1 <= n_episodes <= most:
        raise ValueError(f"n_episodes must be between 1 and {most} (the collector's n_envs), got {n_episodes}")
    return n_episodes


class TorchRLEpisodeCollector:
    """TorchRL's ``Collector`` (``trajs_per_batch``, ``traj_format="cat"``) over ``GymEnv``.

    Same keys and meaning as :class:`FastEpisodeCollector`'s batches, plus the
    policy's own outputs (``logits``, ``action_log_prob``). ``n_envs`` episodes are
    collected one after another from one environment.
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

    def collect(self, n_episodes: int | None = None) -> TensorDictBase:
        """The next ``n_envs`` episodes, or the first ``n_episodes`` of them (the rest are dropped)."""
        n = _episode_count(n_episodes, self.n_envs)
        batch = next(self._batches)
        if n == self.n_envs:
            return batch
        _, lengths = torch.unique_consecutive(batch.get(("collector", "traj_ids")), return_counts=True)
        return batch[: int(lengths[:n].sum())]

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        """TorchRL's collector keeps its own environment state; a resumed run restarts it."""

    def close(self) -> None:
        self._collector.shutdown()
