"""A generic unscented Kalman filter core (after filterpy): sigma points, transform, filter."""
