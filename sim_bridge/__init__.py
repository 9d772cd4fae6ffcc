"""PyBullet stand-in for the paper's 3-DOF arm and its eye-in-hand camera."""
