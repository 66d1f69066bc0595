"""Attitude and survey math, the UKF core, the paper's UKF and the baselines."""
