"""Data files shipped with the package: MJCF models, DBC files and built-in scenarios."""
