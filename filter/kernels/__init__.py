"""The compiled (numba) twins of the Python filters, their cache and their batch runners."""
