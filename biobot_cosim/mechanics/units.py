"""The scaled unit system inside the mechanics: millimetre, milligram, second.

At this scale SI values span 1e-12 (torques in N.m) to 1e3 (densities), which defeats PyBullet's
tolerances; in mm-mg-s units forces are in nN and torques in nN.mm, all of order 1-1e4. Every
conversion between SI (the mechanics' boundary) and these units goes through the factors below.
"""

from __future__ import annotations

LENGTH_M = 1e-3  # 1 length unit = 1 mm
MASS_KG = 1e-6  # 1 mass unit = 1 mg
FORCE_N = MASS_KG * LENGTH_M  # 1 nN (time unit: 1 s)
TORQUE_NM = FORCE_N * LENGTH_M  # 1 nN.mm = 1e-12 N.m
STIFFNESS_N_M = FORCE_N / LENGTH_M  # contact stiffness N/m -> nN/mm
DAMPING_N_S_M = FORCE_N / LENGTH_M  # contact damping, viscous friction N.s/m -> nN.s/mm
