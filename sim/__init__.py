"""Sensor streams: the data contract, the paper's accelerometer noise model and the simulators."""

import ctypes.util
import os

# MuJoCo picks its GL backend when it is first imported: headless offscreen rendering (the
# picture rssbench demo draws) needs EGL, unless the user chose a backend or there is no EGL.
if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"
