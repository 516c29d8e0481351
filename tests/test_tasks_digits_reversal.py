"""The study's own TorchRL tasks: the digits bandit (env=digits) and token reversal (env=reverse), with
the reversal transformer; their specs, rewards, seeds, metrics, collectors, config checks, and two short
learning checks (slow)."""

import functools
import json
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type
from torchrl.modules import ProbabilisticActor

from torchrl_delight.study.envs import OWN_TASKS, check_task_params, describe, task_params
from torchrl_delight.study.envs.digits import DigitsBandit, greedy_error as digits_error, load_digits_split
from torchrl_delight.study.envs.reversal import (
    TokenReversal, evaluation_prompts, greedy_error as reversal_error, reversal_reward,
)
from torchrl_delight.study.trainers.actor_learner import make_own_task_env
from torchrl_delight.study.transformer import ReversalTransformer, reversal_actor, reversal_model
from training import CONFIG_DIR, ROOT, refusal


# --- the digits bandit ----------------------------------------------------------------------------

def test_the_split_is_a_stratified_partition_of_load_digits():
    from sklearn.datasets import load_digits

    data = load_digits()
    (train, train_labels), (test, test_labels) = load_digits_split("train"), load_digits_split("test")
    assert train.shape == (1497, 64) and test.shape == (300, 64) and train.dtype == torch.float32
    assert 0 <= float(torch.cat([train, test]).min()) and float(torch.cat([train, test]).max()) == 1.0
    # Every image of the data set exactly once, with its label: the two parts partition it.
    ours = np.column_stack([torch.cat([train, test]).numpy() * 16, torch.cat([train_labels, test_labels]).numpy()])
    theirs = np.column_stack([data.data, data.target])
    assert np.array_equal(ours[np.lexsort(ours.T)], theirs[np.lexsort(theirs.T)])
    # Each digit holds out its share of the 300, within one image.
    share = np.bincount(data.target) * 300 / len(data.target)
    assert np.all(np.abs(np.bincount(test_labels.numpy(), minlength=10) - share) < 1)
    # One fixed split: the same on every call.
    again, again_labels = load_digits_split("test")
    assert torch.equal(again, test) and torch.equal(again_labels, test_labels)
    with pytest.raises(ValueError, match="split='valid' is not allowed: choose one of train, test"):
        load_digits_split("valid")


def test_digits_specs_and_description():
    env = DigitsBandit(batch=7, seed=0)
    check_env_specs(env)
    task = describe("digits", batch=7)
    assert env.observation_spec["observation"].shape == (7, task["observation_size"])
    assert env.action_spec.n == task["n_actions"] == 10 and env.action_spec.dtype == torch.int64
    assert env.action_spec.shape == (7, *task["action_shape"]) and task["batch_size"] == 7
    assert env.full_done_spec["done"].shape == (7, 1) and env.reward_spec.shape == (7, 1)


def test_digits_reward_is_one_for_the_right_label_only_and_every_step_ends_the_episode():
    env = DigitsBandit(batch=50, seed=3)
    td = env.reset()
    labels = td["label"].clone()
    td["action"] = torch.where(torch.arange(50) % 2 == 0, labels, (labels + 1) % 10)
    out = env.step(td)["next"]
    assert out["reward"].squeeze(-1).tolist() == [1.0 if i % 2 == 0 else 0.0 for i in range(50)]
    assert out["done"].all() and out["terminated"].all()
    # The env scores the images it showed, not a label handed back to it.
    td = env.reset()
    truth = td["label"].clone()
    td["label"] = (truth + 1) % 10
    td["action"] = truth
    assert env.step(td)["next", "reward"].all()


def test_digits_draws_training_images_from_its_own_seeded_stream():
    train, train_labels = load_digits_split("train")
    first, second = DigitsBandit(batch=20, seed=5), DigitsBandit(batch=20, seed=5)
    a = first.reset()
    torch.manual_seed(123)  # the global stream is not the env's
    b = second.reset()
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["label"], b["label"])
    assert not torch.equal(a["label"], DigitsBandit(batch=20, seed=6).reset()["label"])
    assert not torch.equal(a["label"], first.reset()["label"])  # each reset draws anew
    # Shown images are training images, with their own labels.
    rows = {tuple(x): int(y) for x, y in zip(train.numpy().tolist(), train_labels.tolist())}
    assert all(rows[tuple(x)] == int(y) for x, y in zip(a["observation"].numpy().tolist(), a["label"].tolist()))


def _nearest_test_label():
    images, labels = load_digits_split("test")
    return lambda x: labels[torch.cdist(x, images).argmin(1)]


def test_digits_greedy_error_of_an_oracle_a_wrong_and_a_constant_policy():
    label = _nearest_test_label()
    assert digits_error(lambda x: F.one_hot(label(x), 10).float()) == 0.0
    assert digits_error(lambda x: F.one_hot((label(x) + 1) % 10, 10).float()) == 1.0
    _, labels = load_digits_split("test")
    always_three = digits_error(lambda x: F.one_hot(torch.full((len(x),), 3), 10).float())
    assert always_three == pytest.approx(1 - (labels == 3).float().mean().item())


def mlp_policy(hidden=100, seed=0):
    """The paper's MNIST policy: a softmax over a 2-layer ReLU MLP of width 100, as a TorchRL actor."""
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(64, hidden), nn.ReLU(), nn.Linear(hidden, 10))
    return net, ProbabilisticActor(
        TensorDictModule(net, in_keys=["observation"], out_keys=["logits"]), in_keys=["logits"], out_keys=["action"],
        distribution_class=torch.distributions.Categorical, return_log_prob=True,
    )


def test_a_torchrl_collector_steps_digits_with_an_mlp_policy():
    env = DigitsBandit(batch=30, seed=0)
    _, policy = mlp_policy()
    collector = Collector(env, policy, frames_per_batch=60, total_frames=120)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    for batch in batches:
        assert batch.batch_size == (30, 2)
        assert batch["action"].dtype == torch.int64 and batch["action_log_prob"].shape == (30, 2)
        reward = (batch["action"] == batch["label"]).float().unsqueeze(-1)
        assert torch.equal(batch["next", "reward"], reward) and batch["next", "done"].all()
    # Consecutive steps show fresh images (every step ends an episode and the collector resets).
    assert not torch.equal(batches[0]["observation"][:, 0], batches[0]["observation"][:, 1])


# --- token reversal ---------------------------------------------------------------------------------

def test_reversal_specs_groups_and_description():
    env = TokenReversal(prompts=3, samples=4, length=5, vocab=3, seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["group"].tolist() == [0] * 4 + [1] * 4 + [2] * 4
    prompt = td["prompt"].reshape(3, 4, 5)
    assert (prompt == prompt[:, :1]).all()  # a group's rows answer one prompt
    task = describe("reverse", prompts=3, samples=4, length=5, vocab=3)
    assert env.action_spec.shape == (12, *task["action_shape"]) and env.action_spec.n == task["n_actions"] == 3
    assert env.observation_spec["prompt"].shape == (12, task["observation_size"]) and task["batch_size"] == 12
    assert describe("reverse")["action_shape"] == [10] and describe("reverse")["n_actions"] == 2


def test_reversal_reward_exact_only_and_kappa_partial_credit():
    prompt = torch.tensor([[0, 1, 2, 1]] * 6)
    answer = torch.tensor([
        [1, 2, 1, 0],  # exact
        [0, 2, 1, 0],  # wrong at the first token: no credit
        [1, 2, 0, 0],  # right up to token 2
        [1, 0, 1, 0],  # wrong at token 1, right after it: credit up to the first error only
        [1, 2, 1, 1],  # all but the last
        [0, 1, 2, 1],  # the prompt itself
    ])
    assert reversal_reward(prompt, answer).tolist() == [1, 0, 0, 0, 0, 0]
    assert reversal_reward(prompt, answer, kappa=1.0).tolist() == pytest.approx([1, 0, 0.5, 0.25, 0.75, 0])
    assert reversal_reward(prompt, answer, kappa=0.5).tolist() == pytest.approx([1, 0, 0.25, 0.125, 0.375, 0])
    # kappa < 1 below zero (egg's "trap"): partial credit costs
    assert reversal_reward(prompt, answer, kappa=-1.0).tolist() == pytest.approx([1, 0, -0.5, -0.25, -0.75, 0])
    env = TokenReversal(prompts=2, samples=3, length=4, vocab=3, kappa=1.0, seed=1)
    td = env.reset()
    target = td["prompt"].flip(-1)
    td["action"] = target.clone()
    td["action"][1::2, 2] = (target[1::2, 2] + 1) % 3  # odd rows wrong from token 2 on
    assert env.step(td)["next", "reward"].squeeze(-1).tolist() == [1, 0.5, 1, 0.5, 1, 0.5]


def test_reversal_draws_prompts_from_its_own_seeded_stream():
    a = TokenReversal(seed=9).reset()["prompt"]
    torch.manual_seed(1)
    assert torch.equal(a, TokenReversal(seed=9).reset()["prompt"])
    assert not torch.equal(a, TokenReversal(seed=10).reset()["prompt"])
    assert set(a.unique().tolist()) == {0, 1}


def test_reversal_partial_resets_go_by_whole_groups():
    env = TokenReversal(prompts=2, samples=2, length=6, seed=0)
    before = env.reset()["prompt"]
    td = env.reset()
    keep = torch.tensor([True, True, False, False]).unsqueeze(-1)
    after = env.reset(td.set("_reset", keep))["prompt"]
    assert torch.equal(after[2:], td["prompt"][2:]) and not torch.equal(after[:2], before[:2])
    with pytest.raises(ValueError, match="whole groups"):
        env.reset(td.set("_reset", torch.tensor([True, False, False, False]).unsqueeze(-1)))


def test_bad_task_parameters_are_refused_in_one_line():
    for kwargs, message in [
        ({"length": 0}, "env.length=0 is not allowed: must be a positive integer"),
        ({"vocab": 1}, "env.vocab=1 is not allowed: must be an integer >= 2"),
        ({"kappa": 1.5}, "env.kappa=1.5 is not allowed: must be a finite number <= 1"),
        ({"samples": 2.0}, "env.samples=2.0 is not allowed: must be a positive integer"),
    ]:
        with pytest.raises(ValueError, match=message):
            TokenReversal(**kwargs)
    with pytest.raises(ValueError, match="env.batch=0 is not allowed"):
        DigitsBandit(batch=0)
    with pytest.raises(ValueError, match="env.heigth is not a parameter of env.id='reverse'"):
        describe("reverse", heigth=3)


def test_the_transformer_scores_its_sampled_answers_in_one_teacher_forced_pass():
    model = ReversalTransformer(length=6, vocab=3, seed=1)
    prompt = torch.randint(3, (40, 6))
    answer, log_prob = model.sample(prompt, generator=torch.Generator().manual_seed(0))
    logits = model.logits(prompt, answer)
    assert logits.shape == (40, 6, 3) and logits.requires_grad
    scored = logits.log_softmax(-1).gather(-1, answer[..., None]).squeeze(-1)
    assert torch.allclose(scored, log_prob, atol=1e-5)
    # A sample is a draw: not every row the greedy answer (the untrained policy is near uniform).
    greedy, _ = model.sample(prompt, greedy=True)
    assert (answer != greedy).any()
    # The same generator state, the same answers; torch's global stream untouched by it.
    again, _ = model.sample(prompt, generator=torch.Generator().manual_seed(0))
    assert torch.equal(answer, again)


def test_greedy_sampling_follows_the_argmax_path():
    model = ReversalTransformer(length=5, vocab=4, seed=2)
    prompt = torch.randint(4, (50, 5))
    answer, log_prob = model.sample(prompt, greedy=True)
    log_p = model.logits(prompt, answer).log_softmax(-1)
    assert torch.equal(log_p.argmax(-1), answer)  # each token the most likely given the answer before it
    assert torch.allclose(log_p.max(-1).values, log_prob, atol=1e-5)


def test_the_transformer_is_causal_and_reads_the_prompt():
    model = ReversalTransformer(length=4, vocab=2, seed=0)
    prompt = torch.tensor([[0, 1, 1, 0]])
    answer = torch.tensor([[0, 1, 1, 0]])
    other = answer.clone()
    other[0, 2] = 1 - other[0, 2]
    a, b = model.logits(prompt, answer), model.logits(prompt, other)
    assert torch.allclose(a[:, :3], b[:, :3]) and not torch.allclose(a[:, 3], b[:, 3])  # token 3 reads token 2
    assert not torch.allclose(a, model.logits(1 - prompt, answer))
    with pytest.raises(ValueError, match=r"expected \[n, 4\]"):
        model.logits(torch.zeros(1, 5, dtype=torch.int64), torch.zeros(1, 5, dtype=torch.int64))


class Oracle:
    """Answers the reversal (``wrong_from``: flips the answer's token at that index in rows whose prompt starts with 1)."""

    def __init__(self, wrong_from=None, vocab=2):
        self.wrong_from, self.vocab = wrong_from, vocab

    def sample(self, prompt, generator=None, greedy=False):
        answer = prompt.flip(-1).clone()
        if self.wrong_from is not None:
            rows = prompt[:, 0] == 1
            answer[rows, self.wrong_from] = (answer[rows, self.wrong_from] + 1) % self.vocab
        return answer, torch.zeros(answer.shape)


def test_reversal_greedy_error_of_an_oracle_and_of_policies_wrong_by_construction():
    assert reversal_error(Oracle(), length=10, vocab=2) == 0.0
    assert evaluation_prompts(10, 2).unique(dim=0).shape == (1024, 10)  # H = 10, M = 2: every prompt once
    assert reversal_error(Oracle(wrong_from=9), length=10, vocab=2) == 0.5  # wrong on the prompts that start with 1
    assert reversal_error(Oracle(wrong_from=0, vocab=3), length=8, vocab=3, n=600) == pytest.approx(
        (evaluation_prompts(8, 3, 600)[:, 0] == 1).float().mean().item())
    assert reversal_error(ReversalTransformer(4, 2), length=4, vocab=2) > 0.5  # untrained


def test_a_torchrl_collector_steps_reversal_with_the_transformer_actor():
    env = TokenReversal(prompts=4, samples=5, length=6, seed=0)
    model = ReversalTransformer(length=6, vocab=2, seed=0)
    collector = Collector(env, reversal_actor(model), frames_per_batch=40, total_frames=80)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    for batch in batches:
        assert batch.batch_size == (20, 2)
        assert batch["action"].shape == batch["action_log_prob"].shape == (20, 2, 6)
        prompt, action = batch["prompt"].flatten(0, 1), batch["action"].flatten(0, 1)
        assert torch.equal(batch["next", "reward"].flatten(0, 1).squeeze(-1), reversal_reward(prompt, action))
        scored = model.logits(prompt, action).log_softmax(-1).gather(-1, action[..., None]).squeeze(-1)
        assert torch.allclose(scored, batch["action_log_prob"].flatten(0, 1), atol=1e-5)
    # The collector samples (its exploration type is RANDOM): a group's answers differ.
    assert (batches[0]["action"][:5, 0] != batches[0]["action"][:1, 0]).any()


def test_the_actor_is_greedy_outside_a_collector_unless_told_to_explore():
    model = ReversalTransformer(length=5, vocab=2, seed=0)
    actor = reversal_actor(model)
    td = TokenReversal(prompts=10, samples=3, length=5, seed=0).reset()
    greedy, _ = model.sample(td["prompt"], greedy=True)
    assert torch.equal(actor(td.clone())["action"], greedy)
    with set_exploration_type(ExplorationType.RANDOM):
        assert not torch.equal(actor(td.clone())["action"], greedy)
    assert [name for name, _ in actor.named_parameters()][0].startswith("module.model.")


def test_a_picklable_factory_makes_each_task():
    for env_id, params in [("reverse", {"length": 4, "prompts": 2}), ("digits", {"batch": 5})]:
        factory = pickle.loads(pickle.dumps(functools.partial(make_own_task_env, env_id, **params)))
        envs = [factory(), factory()]
        for env in envs:
            env.set_seed(3)
        a, b = (env.reset() for env in envs)
        assert a.batch_size == (describe(env_id, **params)["batch_size"],)
        assert all(torch.equal(a[key], b[key]) for key in a.keys())


# --- the command line -------------------------------------------------------------------------------

def test_the_command_line_refuses_the_gymnasium_loops_and_bad_parameters_on_the_new_tasks():
    assert refusal("env=digits", "method=dpg") == (
        "method=dpg is not allowed on env.id='digits': its loop (pg) trains Gymnasium tasks only; use an actor-learner method")
    assert refusal("env=reverse", "method=ppo").startswith("method=ppo is not allowed on env.id='reverse'")
    assert refusal("env=reverse", "method=delight_dqn").startswith("method=delight_dqn is not allowed")
    assert refusal("env=reverse", "env.length=0") == "env.length=0 is not allowed: must be a positive integer"
    assert refusal("env=reverse", "env.kappa=2") .startswith("env.kappa=2 is not allowed: must be a finite number <= 1")
    assert refusal("env=digits", "env.batch=-3") == "env.batch=-3 is not allowed: must be a positive integer"
    assert refusal("env=reverse", "env.heads=3") == "env.heads=3 is not allowed with env.hidden=64: the heads split the width evenly"
    assert refusal("env=reverse", "env.layers=0") == "env.layers=0 is not allowed: must be a positive integer"


def test_the_env_configs_set_the_papers_settings_and_describe_needs_no_torch():
    import yaml

    digits = yaml.safe_load((CONFIG_DIR / "env" / "digits.yaml").read_text())
    reverse = yaml.safe_load((CONFIG_DIR / "env" / "reverse.yaml").read_text())
    assert (digits["id"], digits["batch"], digits["hidden"], digits["lr_policy"]) == ("digits", 100, 100, 1e-3)
    assert (reverse["id"], reverse["length"], reverse["vocab"], reverse["prompts"], reverse["samples"]) == ("reverse", 10, 2, 10, 10)
    assert (reverse["kappa"], reverse["lr_policy"], reverse["hidden"], reverse["layers"], reverse["heads"]) == (0.0, 3e-4, 64, 2, 2)
    assert digits["learner_updates"] == reverse["learner_updates"] == 10000
    for env in (digits, reverse):  # the configs' parameters are the environments' defaults
        assert check_task_params(env["id"], **task_params(env)) == OWN_TASKS[env["id"]]
    model = reversal_model(reverse)
    assert (model.length, model.vocab, len(model.blocks), model.blocks[0].heads, model.head.in_features) == (10, 2, 2, 2, 64)
    code = ("import sys; from torchrl_delight.study.envs import describe; "
            "print(describe('reverse', length=7)['observation_size'], describe('digits')['n_actions'], 'torch' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["7", "10", "False"]


# --- learning (slow) --------------------------------------------------------------------------------

@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # these small networks: one is fastest, and the run's numbers do not depend on the machine's cores
    yield
    torch.set_num_threads(threads)


@pytest.mark.slow
def test_supervised_cross_entropy_teaches_the_transformer_reversal(one_thread):
    # About 1 s. Seeds 0-4 of the model reach no error at all within 30 updates: 100 leaves a margin.
    torch.manual_seed(0)
    model = ReversalTransformer(length=4, vocab=2, seed=0)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    prompts = torch.Generator().manual_seed(1)
    assert reversal_error(model, 4, 2) > 0.5
    for _ in range(100):
        prompt = torch.randint(2, (100, 4), generator=prompts)
        target = prompt.flip(-1)
        loss = F.cross_entropy(model.logits(prompt, target).flatten(0, 1), target.flatten())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert reversal_error(model, 4, 2) <= 1 / 16  # all 16 prompts, chance 15/16


@pytest.mark.slow
def test_an_mlp_softmax_policy_learns_digits_by_reinforce(one_thread):
    # About 1 s. Held-out error after 600 updates: 0.08, 0.08, 0.07 for seeds 0, 1, 2 (chance 0.9).
    net, policy = mlp_policy(seed=0)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    env = DigitsBandit(batch=100, seed=0)
    torch.manual_seed(0)
    for _ in range(600):
        td = env.reset()
        with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
            policy(td)
        reward = env.step(td)["next", "reward"].squeeze(-1)
        log_prob = torch.distributions.Categorical(logits=net(td["observation"])).log_prob(td["action"])
        loss = -((reward - reward.mean()) * log_prob).mean()  # REINFORCE, the batch's mean reward as baseline
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert digits_error(net) < 0.3  # chance 0.9


@pytest.mark.slow
def test_the_reversal_policy_benchmark_runs(monkeypatch, tmp_path):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import reversal_policy

    threads = torch.get_num_threads()
    out = tmp_path / "reversal.json"
    try:
        rows = reversal_policy.main(["--length", "3", "5", "--answers", "8", "--rounds", "2", "--out", str(out)])
    finally:
        torch.set_num_threads(threads)
    written = json.loads(out.read_text())
    assert written["rows"] == rows and written["measured"]["command"].startswith("python benchmarks/reversal_policy.py")
    assert [row["length"] for row in rows] == [3, 5]
    assert all(row[key] > 0 for row in rows for key in ("sample_ms", "recomputed_ms", "sample_share", "score_ms"))
