import os

import pytest
import torch

os.environ.setdefault("RL_WARNINGS", "False")


@pytest.fixture(autouse=True)
def _seeded():
    torch.manual_seed(0)
    yield
