"""Root pytest set-up, loaded for tests/ and notebooks/ alike.

nbval starts each notebook's kernel from this process's environment, so the variables set here are
what the notebooks see: quick budgets, headless rendering, and one thread per process (pytest runs two
worker processes, see pyproject's addopts; a kernel with two threads beside them would oversubscribe two
cores). What nbval compares does not depend on the thread count (docs/testing.md).
"""

import os

os.environ["DACAIRL_QUICK"] = "1"
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")
