"""Collection paths that hand the losses TorchRL-layout batches.

The fast paths step plain Gymnasium environments, call the policy's ``nn.Module``
once per step (batched over environments) with no distribution objects, and build
one TensorDict per batch of episodes instead of one per step. The ``torchrl``
paths use TorchRL's ``Collector`` and give batches with the same keys and meaning.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np
from gymnasium.utils import seeding as gym_seeding
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

from torchrl_delight.envs import env_rng_state, make_gym_env, set_env_rng_state, shaped_reward
from torchrl_delight.replay import nested_tensordict
from torchrl_delight.transforms import make_torchrl_env

# Seeds of the environments of one run: env i starts from seed + ENV_SEED_STRIDE * i.
ENV_SEED_STRIDE = 10_000


@dataclass
class EpisodeStats:
    true_return: float
    shaped_return: float
    length: int


def episode_stats(batch: TensorDictBase) -> list[EpisodeStats]:
    """Per-episode returns and lengths of a batch of whole episodes, in order."""
    traj_ids = batch.get(("collector", "traj_ids"))
    _, lengths = torch.unique_consecutive(traj_ids, return_counts=True)
    true = batch.get(("next", "true_reward")).squeeze(-1).split(lengths.tolist())
    shaped = batch.get(("next", "reward")).squeeze(-1).split(lengths.tolist())
    return [
        EpisodeStats(float(t.sum()), float(s.sum()), int(n)) for t, s, n in zip(true, shaped, lengths.tolist())
    ]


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


def seeded_torchrl_env(env_id: str, reward_shaping: str, seed: int):
    """A TorchRL env whose first reset (the Collector's) is Gymnasium's ``reset(seed=seed)``.

    ``set_seed`` resets the env once itself, so the Collector's own reset would be a
    second episode start; re-seeding the Gymnasium RNG afterwards makes both paths
    start from the same state.
    """
    env = make_torchrl_env(env_id, reward_shaping)
    env.set_seed(seed)
    env.base_env._env.unwrapped._np_random, _ = gym_seeding.np_random(seed)
    return env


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
