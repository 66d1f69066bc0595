"""Sensor streams: the data contract, the paper's accelerometer noise model and the simulators."""

import os

# MuJoCo picks its GL backend when it is first imported: headless offscreen rendering (the
# pictures of rssbench demo) needs EGL unless the user chose otherwise.
os.environ.setdefault("MUJOCO_GL", "egl")
