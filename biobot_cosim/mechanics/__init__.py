"""The mechanics layer: the robot's parameters and layout, the force laws of its legs and
joints, the implicit step, the PyBullet world and the independent planar reference. SI units at
its boundary, scaled mm-mg-s units inside (``units``). Knows nothing of FMUs or scenarios."""
