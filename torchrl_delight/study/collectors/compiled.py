"""Whole episodes of a population's softmax policies on compiled slots (CartPole-v1, Acrobot-v1),
as one compiled call: the policies' forward, each member's action draws, the environments
and the writes, with Python once per batch of episodes instead of once per step.

:class:`~torchrl_delight.study.collectors.episodes.FastEpisodeCollector` hands a batch to
:func:`run_episodes` where its slots, sampler and policy allow it (:func:`compiled_policy`);
the batch is the one its step-by-step loop collects: the same draws from each member's
stream, the same dynamics (the slots' own compiled steps), the policy's logits to float32
rounding (a dot product summed in order here, by the BLAS kernel there), so an action can
differ only where a draw falls within rounding of its action's probability
(``tests/test_compiled_episodes.py`` compares the two). Numba is imported with this module, which
the collector imports only when it has compiled slots.
"""

from __future__ import annotations

import numba
import numpy as np

from torchrl_delight.study.envs.slots import AcrobotSlots, CartPoleSlots, _acrobot_step, _cartpole_step

# The slots' steps, compiled with the loop below that calls them (a signature-typed dispatcher,
# as the slots' own are, compiles when it is made: both tasks' on import); Numba's on-disk cache
# keeps every function compiled here for the next process.
_cartpole = numba.njit(cache=True)(_cartpole_step)
_acrobot = numba.njit(cache=True)(_acrobot_step)


def compiled_policy(envs, policy, sampler, deterministic: bool, reward_shaping: str):
    """The policy's NumPy weights ``(weight1, bias1, weight2, bias2)`` where a batch on ``envs`` can be
    collected by :func:`run_episodes` (compiled slots, a sampled softmax policy that exposes them,
    the task's own rewards); None otherwise."""
    weights = getattr(policy, "numpy_weights", None)
    plain = not deterministic and reward_shaping == "none" and sampler.draw_kind == "uniform"
    return weights if plain and type(envs) in _EPISODE_LOOPS and weights is not None else None


def run_episodes(envs, weights, draws, live: np.ndarray, n_envs: int, obs, action, reward, terminated, truncated,
                 lengths) -> None:
    """Step the ``live`` slots' episodes to their ends, writing as the step-by-step loop writes
    (``obs[t + 1, slot]``, ``action[t, slot]``, ``reward[t, slot]``, the last step's flags, the lengths).

    ``draws`` is the collector's :class:`~torchrl_delight.study.collectors.episodes.MemberDraws`:
    the compiled loop stops where a member could run out of its block of draws, and goes on
    after a refill.
    """
    live = np.array(live, dtype=np.int64)  # compacted in place as episodes end
    episodes = _EPISODE_LOOPS[type(envs)]
    t, n_live = 0, len(live)
    while n_live:
        t, n_live = episodes(envs.state, envs.steps, envs.max_episode_steps, live, n_live, t, *weights,
                             n_envs, draws.table, draws.cursor, obs, action, reward, terminated, truncated, lengths)
        if n_live:
            draws.refill()
    draws.invalidate()


@numba.njit(cache=True)
def _logits(x, weight1, bias1, weight2, bias2, k, hidden, out):
    """Member k's ``relu(x W1^T + b1) W2^T + b2``, in float32, each product summed before its bias is added."""
    for h in range(weight1.shape[1]):
        acc = np.float32(0.0)
        for i in range(weight1.shape[2]):
            acc += x[i] * weight1[k, h, i]
        acc += bias1[k, 0, h]
        hidden[h] = acc if acc > 0 else np.float32(0.0)
    for a in range(weight2.shape[1]):
        acc = np.float32(0.0)
        for h in range(weight2.shape[2]):
            acc += hidden[h] * weight2[k, a, h]
        out[a] = acc + bias2[k, 0, a]


@numba.njit(cache=True)
def _sample(logits, u):
    """The action :class:`~torchrl_delight.study.collectors.actions.CategoricalActions` draws with ``u``."""
    n = logits.shape[0]
    if n == 2:
        first = np.float32(0.5) + np.float32(0.5) * np.tanh(np.float32(0.5) * (logits[0] - logits[1]))
        return 1 if first < u else 0
    top = logits.max()
    total = np.float32(0.0)
    cumulative = np.empty(n, np.float32)
    for a in range(n):
        total += np.exp(logits[a] - top)
        cumulative[a] = total
    threshold = u * total
    index = 0
    for a in range(n):
        if cumulative[a] < threshold:
            index += 1
    return min(index, n - 1)


@numba.njit(cache=True)
def _act(live, n_live, t, weight1, bias1, weight2, bias2, n_envs, draws, next_draw, obs, hidden, logits, actions):
    """The first ``n_live`` slots' actions at time ``t``; False, with nothing drawn, where a member's draws might run short."""
    block = draws.shape[1]
    for j in range(n_live):
        if next_draw[live[j] // n_envs] + n_envs > block:
            return False
    for j in range(n_live):
        k = live[j] // n_envs
        _logits(obs[t, live[j]], weight1, bias1, weight2, bias2, k, hidden, logits)
        actions[j] = _sample(logits, draws[k, next_draw[k]])
        next_draw[k] += 1
    return True


@numba.njit(cache=True)
def _record(live, n_live, t, actions, step_obs, step_reward, ended_terminal, ended_truncated, obs, action, reward,
            terminated, truncated, lengths):
    """Step ``t``'s writes, as the step-by-step loop writes them; returns how many slots go on, compacted to the front of ``live``."""
    kept = 0
    for j in range(n_live):
        slot = live[j]
        obs[t + 1, slot] = step_obs[j]
        action[t, slot] = actions[j]
        reward[t, slot] = step_reward[j]
        terminated[slot] = ended_terminal[j]
        truncated[slot] = ended_truncated[j]
        lengths[slot] = t + 1
        if not (ended_terminal[j] or ended_truncated[j]):
            live[kept] = slot
            kept += 1
    return kept


# One loop per slot kind (Numba caches no function that takes another as an argument), so that a
# run compiles its own task's only. Each steps the first ``n_live`` slots of ``live`` from time ``t``
# until all have ended or a member's draws might run short, and returns ``(t, n_live)`` there.

@numba.njit(cache=True)
def _cartpole_episodes(state, steps, max_steps, live, n_live, t, weight1, bias1, weight2, bias2, n_envs, draws,
                       next_draw, obs, action, reward, terminated, truncated, lengths):
    hidden, logits = np.empty(weight1.shape[1], np.float32), np.empty(weight2.shape[1], np.float32)
    actions, step_obs, step_reward = np.empty(n_live, np.int64), np.empty((n_live, obs.shape[2]), np.float32), np.ones(n_live)
    ended_terminal, ended_truncated = np.empty(n_live, np.bool_), np.empty(n_live, np.bool_)
    while n_live > 0:
        if not _act(live, n_live, t, weight1, bias1, weight2, bias2, n_envs, draws, next_draw, obs, hidden, logits, actions):
            break
        _cartpole(state, steps, live[:n_live], actions[:n_live], max_steps, step_obs[:n_live], ended_terminal[:n_live],
                  ended_truncated[:n_live])
        n_live = _record(live, n_live, t, actions, step_obs, step_reward, ended_terminal, ended_truncated, obs, action,
                         reward, terminated, truncated, lengths)
        t += 1
    return t, n_live


@numba.njit(cache=True)
def _acrobot_episodes(state, steps, max_steps, live, n_live, t, weight1, bias1, weight2, bias2, n_envs, draws,
                      next_draw, obs, action, reward, terminated, truncated, lengths):
    hidden, logits = np.empty(weight1.shape[1], np.float32), np.empty(weight2.shape[1], np.float32)
    actions, step_obs, step_reward = np.empty(n_live, np.int64), np.empty((n_live, obs.shape[2]), np.float32), np.ones(n_live)
    ended_terminal, ended_truncated = np.empty(n_live, np.bool_), np.empty(n_live, np.bool_)
    while n_live > 0:
        if not _act(live, n_live, t, weight1, bias1, weight2, bias2, n_envs, draws, next_draw, obs, hidden, logits, actions):
            break
        _acrobot(state, steps, live[:n_live], actions[:n_live], max_steps, 2.0, step_obs[:n_live], step_reward[:n_live],
                 ended_terminal[:n_live], ended_truncated[:n_live])
        n_live = _record(live, n_live, t, actions, step_obs, step_reward, ended_terminal, ended_truncated, obs, action,
                         reward, terminated, truncated, lengths)
        t += 1
    return t, n_live


_EPISODE_LOOPS = {CartPoleSlots: _cartpole_episodes, AcrobotSlots: _acrobot_episodes}
