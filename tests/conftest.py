import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# the fixtures (demonet_cmd, demonet_bus, paper, paper_videos, ...) come from demonet.testing
