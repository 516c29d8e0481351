"""The study's actor-critic REINFORCE with the delight gate, written the usual slow hand-made way.

Plain Gymnasium + PyTorch, no TorchRL: a ``Categorical`` per step, log-probs kept
with their graphs until the episode ends, one update per episode. A second,
labelled baseline: ``plain_pg.py`` is the efficient one that ratios are quoted against.
"""

from __future__ import annotations

import time

import gymnasium as gym
import torch
from torch import nn
from torch.distributions import Categorical

from plain_pg import discounted_returns, mlp  # the same networks and returns as the efficient loop


def train(env_id="CartPole-v1", episodes=300, seed=0, hidden=128, lr=1e-3, gamma=0.99, eta=1.0):
    """Returns per-episode ``(env_steps_so_far, seconds_so_far, length)``."""
    torch.manual_seed(seed)
    env = gym.make(env_id)
    n_obs, n_act = env.observation_space.shape[0], env.action_space.n
    actor, critic = mlp(n_obs, hidden, n_act), mlp(n_obs, hidden, 1)
    optimizer = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=lr)
    log, steps, start = [], 0, time.perf_counter()
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        observations, log_probs, rewards, done = [], [], [], False
        while not done:
            x = torch.as_tensor(obs, dtype=torch.float32)
            dist = Categorical(logits=actor(x))
            action = dist.sample()
            observations.append(x)
            log_probs.append(dist.log_prob(action))
            obs, reward, terminated, truncated, _ = env.step(action.item())
            rewards.append(reward)
            done = terminated or truncated
        returns = discounted_returns(rewards, gamma)
        values = critic(torch.stack(observations)).squeeze(-1)
        advantage = returns - values.detach()
        log_prob = torch.stack(log_probs)
        gate = torch.sigmoid(advantage * -log_prob.detach() / eta)
        loss = -(gate * advantage * log_prob).mean() + nn.functional.mse_loss(values, returns)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        steps += len(rewards)
        log.append((steps, time.perf_counter() - start, len(rewards)))
    env.close()
    return log
