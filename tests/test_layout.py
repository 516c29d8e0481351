"""The library (the gate and the losses) stands on its own: it imports nothing from the study application."""

import subprocess
import sys

import pytest

from training import ROOT

# Every module of the package outside torchrl_delight.study, imported with the study
# made unimportable; then the public names and one forward of each loss.
CODE = """
import pkgutil, sys
sys.modules["torchrl_delight.study"] = None  # any import of the application now fails
import torchrl_delight
library = [m.name for m in pkgutil.walk_packages(torchrl_delight.__path__, "torchrl_delight.")
           if not m.name.startswith("torchrl_delight.study")]
for name in library:
    __import__(name)
for name in torchrl_delight.__all__:
    getattr(torchrl_delight, name)
sys.path.insert(0, "tests")
from helpers import critic, discrete_actor, q_actor, transitions
torchrl_delight.DelightReinforceLoss(discrete_actor(), critic())(transitions())
torchrl_delight.DelightDQNLoss(q_actor(), action_space="categorical")(transitions(one_hot=False))
print(sorted(library))
print(sorted(m for m in sys.modules if m.startswith("torchrl_delight.study")))
"""


@pytest.mark.slow
def test_the_library_imports_nothing_from_the_application():
    result = subprocess.run([sys.executable, "-c", CODE], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    library, application = result.stdout.strip().splitlines()[-2:]
    assert "'torchrl_delight.objectives.dqn'" in library and "'torchrl_delight.gate'" in library
    assert application == "['torchrl_delight.study']"  # only the blocking entry itself


def test_the_top_level_exports_only_the_delight_gate_api():
    import torchrl_delight

    assert {"DelightReinforceLoss", "DelightDQNLoss", "delight_gate", "surprisal", "delight"} <= set(torchrl_delight.__all__)
    assert not any(name.endswith("Adam") for name in torchrl_delight.__all__)  # the study's optimizer stays in the study
