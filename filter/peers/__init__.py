"""Peer filters from other projects (VQF, Fusion AHRS) behind the project's interface."""
