"""The truck: vehicle spec, tricycle kinematics, traction limits and dead reckoning (paper §3)."""
