"""The README's code examples run as written."""

import re

import pytest

from training import ROOT


def readme_examples():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_both_loss_examples():
    examples = readme_examples()
    assert any("DelightReinforceLoss" in e for e in examples) and any("DelightDQNLoss" in e for e in examples)


@pytest.mark.parametrize("index", range(len(readme_examples())))
def test_readme_example_runs(index):
    namespace = {}
    exec(compile(readme_examples()[index], f"README.md example {index}", "exec"), namespace)
    out = namespace["out"]
    assert all(value.isfinite().all() for value in out.values())
