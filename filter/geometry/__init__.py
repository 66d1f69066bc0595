"""Quaternions, rotations and the survey equations: the math every filter shares."""
