"""Token reversal, the Delightful Distributed Policy Gradient paper's sequence task (``env=reverse``).

A prompt of ``length`` (H) tokens over a vocabulary of ``vocab`` (M) tokens; the answer
should be its reversal. The policy writes the answer one token at a time (each token an
action, :class:`~torchrl_delight.study.transformer.ReversalTransformer`), and the answer as
a whole is one step of the environment: its reward is ``kappa * c + (1 - kappa) *
[exact]`` (:func:`reversal_reward`), ``c`` the fraction of the answer right up to its
first error, so ``kappa = 0`` (the default) pays 1 for an exact reversal only, as in
the paper's figures. Each batch holds ``prompts`` prompts, each answered ``samples``
times side by side (the learner's baseline is the mean reward of a prompt's group).
The task's metric is the greedy answer's exact-match error on fresh prompts
(:func:`greedy_error`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, Unbounded

from torchrl_delight.study.envs.one_step import OneStepEnv
from torchrl_delight.study.envs.tasks import OWN_TASKS, check_task_params
from torchrl_delight.study.transformer import ReversalTransformer, reversal_actor

EVAL_SEED = 12_345  # greedy_error's prompts, unless a generator is given: the same ones at every evaluation


def reversal_reward(prompt: torch.Tensor, answer: torch.Tensor, kappa: float = 0.0) -> torch.Tensor:
    """``kappa * c + (1 - kappa) * [answer == reversed prompt]`` per row (``[n, H]`` -> ``[n]``, float32),
    ``c`` the fraction of the answer's tokens right before its first wrong one.

    >>> prompt = torch.tensor([[0, 0, 1, 1]] * 3)
    >>> answer = torch.tensor([[1, 1, 0, 0], [1, 1, 1, 0], [0, 1, 0, 0]])  # exact; right up to token 2; wrong at once
    >>> reversal_reward(prompt, answer).tolist(), reversal_reward(prompt, answer, kappa=1.0).tolist()
    ([1.0, 0.0, 0.0], [1.0, 0.5, 0.0])
    """
    right = answer == prompt.flip(-1)
    correct = right.cumprod(-1).sum(-1)  # tokens right up to the first error
    exact = (correct == prompt.shape[-1]).to(torch.float32)
    if kappa == 0:
        return exact
    return kappa * correct.to(torch.float32) / prompt.shape[-1] + (1 - kappa) * exact


class TokenReversal(OneStepEnv):
    """Token reversal as a TorchRL environment: ``prompts * samples`` answers a step, one step an episode.

    Keys (all leading with the env's ``batch_size``, ``[prompts * samples]``; each prompt's
    ``samples`` rows are consecutive):

    - ``prompt``: int64 ``[n, H]``, tokens in ``0..M-1``;
    - ``group``: int64 ``[n]``, which of the batch's prompts a row answers (``0..prompts-1``);
    - ``action``: int64 ``[n, H]``, the answer;
    - ``reward``: float32 ``[n, 1]`` (:func:`reversal_reward`);
    - ``done`` / ``terminated``: ``[n, 1]``, true after every step.

    The reward is computed from the prompts the env drew (not from a ``prompt`` the caller
    passes back). Each reset draws ``prompts`` prompts, uniformly, from the env's own
    ``torch.Generator`` (:meth:`set_seed`). A partial reset (TorchRL's ``"_reset"``) must
    reset whole groups.

    >>> env = TokenReversal(prompts=2, samples=3, length=4, seed=0)
    >>> td = env.reset()
    >>> td["prompt"].shape, td["group"].tolist()
    (torch.Size([6, 4]), [0, 0, 0, 1, 1, 1])
    >>> td["action"] = td["prompt"].flip(-1)  # an oracle, for the example
    >>> env.step(td)["next", "reward"].flatten().tolist()
    [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    """

    _defaults = OWN_TASKS["reverse"]

    def __init__(self, prompts: int = _defaults["prompts"], samples: int = _defaults["samples"],
                 length: int = _defaults["length"], vocab: int = _defaults["vocab"], kappa: float = _defaults["kappa"],
                 seed: int | None = None):
        values = check_task_params("reverse", prompts=prompts, samples=samples, length=length, vocab=vocab, kappa=kappa)
        self.prompts, self.samples, self.length, self.vocab = (values[k] for k in ("prompts", "samples", "length", "vocab"))
        self.kappa = float(values["kappa"])
        n = self.prompts * self.samples
        super().__init__(n)
        self._group = torch.arange(self.prompts).repeat_interleave(self.samples)
        self._prompt = torch.zeros(n, self.length, dtype=torch.int64)  # the prompts answered now
        self.observation_spec = Composite(
            prompt=Categorical(self.vocab, shape=(n, self.length), dtype=torch.int64),
            group=Categorical(self.prompts, shape=(n,), dtype=torch.int64),
            shape=(n,),
        )
        self.action_spec = Categorical(self.vocab, shape=(n, self.length), dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32)
        if seed is not None:
            self.set_seed(seed)

    def _observe(self, **extra) -> TensorDict:
        return TensorDict({"prompt": self._prompt.clone(), "group": self._group.clone(), **extra}, batch_size=self.batch_size)

    def _draw(self, mask: torch.Tensor | None) -> None:
        fresh = torch.randint(self.vocab, (self.prompts, self.length), generator=self._generator)
        fresh = fresh.repeat_interleave(self.samples, 0)
        if mask is None:
            self._prompt = fresh
        else:  # whole groups only: a group's rows answer one prompt
            mask = mask.reshape(self.prompts, self.samples)
            if not (mask == mask[:, :1]).all():
                raise ValueError("a partial reset of TokenReversal must reset whole groups (a prompt's samples rows together)")
            rows = mask.reshape(-1, 1)
            self._prompt = torch.where(rows, fresh, self._prompt)

    def _reward(self, action: torch.Tensor) -> torch.Tensor:
        return reversal_reward(self._prompt, action, self.kappa).unsqueeze(-1)


def evaluation_prompts(length: int, vocab: int, n: int = 1024, generator: torch.Generator | None = None) -> torch.Tensor:
    """:func:`greedy_error`'s prompts: every one of the ``vocab ** length`` prompts, once, where there are at most ``n``
    (the error is then exact); else ``n`` drawn uniformly from ``generator`` (one seeded with :data:`EVAL_SEED` if None)."""
    if vocab ** length <= n:
        codes = torch.arange(vocab ** length)[:, None] // vocab ** torch.arange(length - 1, -1, -1)
        return codes % vocab
    if generator is None:
        generator = torch.Generator().manual_seed(EVAL_SEED)
    return torch.randint(vocab, (n, length), generator=generator)


@torch.no_grad()
def greedy_answers(model, length: int, vocab: int, n: int = 1024,
                   generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """``model``'s greedy answers to :func:`evaluation_prompts`, with the prompts' reversals: ``(answer, reversal)``."""
    prompt = evaluation_prompts(length, vocab, n, generator)
    answer, _ = model.sample(prompt, greedy=True)
    return answer, prompt.flip(-1)


def greedy_error(model, length: int, vocab: int, n: int = 1024, generator: torch.Generator | None = None) -> float:
    """The exact-match error of ``model``'s greedy answers (``model.sample(prompt, greedy=True)``) on
    :func:`evaluation_prompts`: at H = 10, M = 2 all 1,024 prompts, so the error is exact."""
    return exact_match_error(*greedy_answers(model, length, vocab, n, generator))


def exact_match_error(answer: torch.Tensor, reversal: torch.Tensor) -> float:
    """The share of answers (rows) that differ from their reversal in any token."""
    return (answer != reversal).any(-1).to(torch.float32).mean().item()


def answer_statistics(model, length: int, vocab: int, n: int = 1024) -> dict:
    """What ``model``'s greedy answers get wrong: their exact-match error, the mean number of tokens right before the
    first error, and the share of each token in the answers (``token_share``) and in the reversals (``reversal_share``):
    a policy pushed away from a token everywhere writes it less often than the reversals hold it."""
    answer, reversal = greedy_answers(model, length, vocab, n)
    right = (answer == reversal).to(torch.int64)
    return {
        "greedy_error": exact_match_error(answer, reversal),
        "right_prefix": right.cumprod(-1).sum(-1).to(torch.float32).mean().item(),
        "token_share": torch.bincount(answer.reshape(-1), minlength=vocab).div(answer.numel()).tolist(),
        "reversal_share": torch.bincount(reversal.reshape(-1), minlength=vocab).div(reversal.numel()).tolist(),
    }


__all__ = [
    "EVAL_SEED", "ReversalTransformer", "TokenReversal", "answer_statistics", "evaluation_prompts", "exact_match_error",
    "greedy_answers",
    "greedy_error", "reversal_actor", "reversal_reward",
]
