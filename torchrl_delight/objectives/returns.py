"""TD(1) returns computed directly: on whole episodes, the Monte-Carlo return-to-go.

TorchRL's ``TD1Estimator`` evaluates the same recursion through its generic value
estimator machinery, whose overhead dominates a small network's update; the losses
use :func:`td1_returns` when their estimator is a plain ``TD1Estimator``.
"""

from __future__ import annotations

import numpy as np
import torch


def td1_returns(
    reward: torch.Tensor,
    next_value: torch.Tensor,
    done: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    time_dim: int,
) -> torch.Tensor:
    """TorchRL's TD(1) return, ``vec_td1_return_estimate`` semantics, along ``time_dim``.

    Backwards in time: ``G_t = r_t + gamma (1 - terminated_t) X_t``, where ``X_t`` is
    ``V(s'_t)`` where the trajectory ends without terminating (``done`` but not
    ``terminated``: truncation) and at the last step of the batch, and ``G_{t+1}``
    otherwise. So a batch of whole episodes gives each step its discounted
    return-to-go, bootstrapped only where an episode was cut short.

    Args:
        reward, next_value, done, terminated: tensors of one shape (``[*batch, T, *F]``).
        gamma: the discount, a number.
        time_dim: the time dimension (negative, counted from the end).

    Examples:
        >>> import torch
        >>> reward = torch.ones(1, 3, 1)
        >>> end = torch.tensor([False, False, True]).reshape(1, 3, 1)
        >>> td1_returns(reward, torch.zeros(1, 3, 1), end, end, gamma=0.5, time_dim=-2).flatten().tolist()
        [1.75, 1.5, 1.0]
    """
    # The recursion runs in float64 on the CPU: G_t = bias_t + carry_t * G_{t+1}.
    as_array = lambda x: np.moveaxis(x.detach().to("cpu", torch.float64).numpy(), time_dim, 0)  # noqa: E731
    reward_a, next_a = as_array(reward), as_array(next_value)
    done_a, terminated_a = as_array(done.to(torch.float64)), as_array(terminated.to(torch.float64))
    discount = gamma * (1.0 - terminated_a)
    cut = done_a * (1.0 - terminated_a)  # episode ended without terminating: bootstrap V(s')
    bias = reward_a + discount * cut * next_a
    carry = discount * (1.0 - cut)
    out = np.zeros_like(reward_a)
    # Past the last step that does not terminate, every return is its reward alone.
    live = np.flatnonzero(terminated_a.reshape(terminated_a.shape[0], -1).min(axis=1) < 1)
    last = int(live[-1]) + 1 if len(live) else 0
    out[last:] = reward_a[last:]
    following = out[last] if last < len(out) else next_a[-1]
    for t in range(last - 1, -1, -1):
        following = out[t] = bias[t] + carry[t] * following
    return torch.from_numpy(np.moveaxis(out, 0, time_dim)).to(device=reward.device, dtype=reward.dtype)
