"""The README's code examples run as written; the README and docs/ stay short and their links resolve."""

import re

import pytest

from training import ROOT

PAGES = ["README.md", *sorted(str(path.relative_to(ROOT)) for path in (ROOT / "docs").glob("*.md"))]


def readme_examples():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_both_loss_examples():
    examples = readme_examples()
    assert any("DelightReinforceLoss" in e for e in examples) and any("DelightDQNLoss" in e for e in examples)


@pytest.mark.slow  # each example trains for a while (200 REINFORCE episodes; 4,000 DQN frames)
@pytest.mark.parametrize("index", range(len(readme_examples())))
def test_readme_example_runs(index):
    namespace = {}
    exec(compile(readme_examples()[index], f"README.md example {index}", "exec"), namespace)
    out = namespace["out"]
    assert all(value.isfinite().all() for value in out.values())


def test_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


def test_readme_gives_the_install_and_both_test_commands():
    text = (ROOT / "README.md").read_text()
    for command in (
        'pip install -e ".[test]" -c constraints.txt',
        'python -m pytest -n 2 -m "not slow"',
        "python -m pytest -n 2 --durations=20",
    ):
        assert command in text, command


def anchors(path):
    """GitHub's anchors for a page's headings: lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    headings = re.findall(r"^#{1,6} +(.+?) *$", text, flags=re.M)
    return {re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-") for heading in headings}


@pytest.mark.parametrize("page", PAGES)
def test_links_resolve(page):
    path = ROOT / page
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        file, _, anchor = target.partition("#")
        linked = (path.parent / file).resolve() if file else path
        if not linked.exists() or (anchor and linked.suffix == ".md" and anchor not in anchors(linked)):
            broken.append(target)
    assert not broken, f"{page}: {broken}"
