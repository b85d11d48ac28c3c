import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
ROOT = Path(__file__).resolve().parent.parent
DEMONET = str(Path(sys.executable).parent / "demonet")


@pytest.fixture
def demonet_cmd():
    return [DEMONET]
