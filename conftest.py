"""Root pytest set-up, loaded for tests/ and notebooks/ alike.

nbval starts each notebook's kernel from this process's environment, so the variables set here are
what the notebooks see: quick budgets and headless rendering.
"""

import os

os.environ["DACAIRL_QUICK"] = "1"
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MUJOCO_GL", "egl")
