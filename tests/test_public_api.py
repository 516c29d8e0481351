"""The library (``torchrl_delight`` outside ``study/``) touches only public names of its dependencies.

Each module's syntax tree is walked for the three ways code reaches a private name:

- importing one: ``from torch.x import _y``, or a private module, ``import torch._x`` /
  ``from torch._x import y`` (any dotted part that starts with ``_`` and is not a dunder);
- reading one as an attribute, ``something._x``, where ``something`` is not ``self``,
  ``cls`` or ``super()`` (a class's own members and those of the TorchRL classes it
  subclasses), nor a base class of a class the module defines (``DQNLoss._AcceptedKeys``,
  what a TorchRL loss subclass extends), nor a class or function the module itself
  defines, nor a name imported from ``torchrl_delight`` (the library's own modules are
  not dependencies);
- the same through ``getattr``/``setattr``/``hasattr``/``delattr`` with a literal name.

The application (``study/``) may use more; these modules are what a TorchRL user imports.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from training import ROOT

PACKAGE = ROOT / "torchrl_delight"
DEPENDENCIES = ("torch", "tensordict", "torchrl")
OWN = "torchrl_delight"


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def library_modules() -> list[Path]:
    return sorted(path for path in PACKAGE.rglob("*.py") if "study" not in path.relative_to(PACKAGE).parts)


def is_self_like(node: ast.expr) -> bool:
    """``self``, ``cls`` or a ``super()`` call (with or without arguments)."""
    if isinstance(node, ast.Name):
        return node.id in ("self", "cls")
    return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "super"


def violations(source: str, filename: str = "<source>") -> list[str]:
    """Every use of a dependency's private name in ``source``, as ``line: what``."""
    tree = ast.parse(source, filename)
    defined = {node.name for node in tree.body if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
    own_imports = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == OWN:
            own_imports.update(alias.asname or alias.name for alias in node.names)
    bases = {
        base.id for node in ast.walk(tree) if isinstance(node, ast.ClassDef) for base in node.bases
        if isinstance(base, ast.Name)
    }
    allowed = defined | own_imports | bases
    found = []  # (line, column, what)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] in DEPENDENCIES and any(private(part) for part in parts):
                    found.append((node.lineno, node.col_offset, f"import {alias.name}"))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in DEPENDENCIES:
            if any(private(part) for part in node.module.split(".")):
                found.append((node.lineno, node.col_offset, f"from {node.module} import ..."))
            found += [(node.lineno, node.col_offset, f"from {node.module} import {a.name}") for a in node.names if private(a.name)]
        elif isinstance(node, ast.Attribute) and private(node.attr):
            base = node.value
            if is_self_like(base) or (isinstance(base, ast.Name) and base.id in allowed):
                continue
            found.append((node.lineno, node.col_offset, ast.unparse(node)))
        elif (
            isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in ("getattr", "setattr", "hasattr", "delattr") and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)
            and private(node.args[1].value) and not is_self_like(node.args[0])
        ):
            found.append((node.lineno, node.col_offset, ast.unparse(node)))
    return [f"{line}: {what}" for line, _, what in sorted(found)]


def test_the_checker_sees_each_kind_of_private_use():
    source = '''
import torch._dynamo
from torch.nn.modules import module as _modules
from torch._C import something
from torchrl.objectives.utils import _sum_td_features
from torchrl_delight.gate import _variance
from tensordict import TensorDict
from torchrl.objectives import DQNLoss

class Loss(DQNLoss):
    class _AcceptedKeys(DQNLoss._AcceptedKeys):
        pass

    def _own(self):
        return self._cache, super()._apply, cls._x if False else None

def _helper(network):
    a = TensorDict._new_unsafe({})
    b = network._forward_hooks
    c = self.value_network._parameters
    d = getattr(network, "_kwargs")
    e = _modules._global_forward_hooks
    f = Loss._own, _helper._cache, _variance._y, network.__dict__, getattr(self, "_z")
    return torch.optim._functional
'''
    assert [line.split(": ", 1)[1] for line in violations(source)] == [
        "import torch._dynamo",
        "from torch._C import ...",
        "from torchrl.objectives.utils import _sum_td_features",
        "TensorDict._new_unsafe",
        "network._forward_hooks",
        "self.value_network._parameters",
        "getattr(network, '_kwargs')",
        "_modules._global_forward_hooks",
        "torch.optim._functional",
    ]


def test_the_library_is_every_module_outside_the_study():
    names = {path.relative_to(PACKAGE).as_posix() for path in library_modules()}
    assert {"__init__.py", "gate.py", "objectives/dqn.py", "objectives/reinforce.py", "objectives/common.py"} <= names
    assert not any(name.startswith("study/") for name in names)


@pytest.mark.parametrize("path", library_modules(), ids=lambda path: path.relative_to(PACKAGE).as_posix())
def test_a_library_module_uses_only_public_names_of_torch_tensordict_and_torchrl(path):
    found = violations(path.read_text(), str(path))
    assert not found, f"{path.relative_to(ROOT)} uses private names:\n" + "\n".join(found)
