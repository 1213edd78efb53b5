"""Physical constants, SI, defined once for every plant, sensor and controller model."""

#: Standard gravity, m/s², as the thesis prints it and RotorS's worlds use it.
GRAVITY = 9.81
