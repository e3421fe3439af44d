import os

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
# Two MuJoCo threads share the two cores with torch: keep torch on one.
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
