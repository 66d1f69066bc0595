"""Sensor streams: the data contract, the paper's accelerometer noise model and the simulators."""
