"""The infrared module (paper §6): laser-stripe 3D sensing, joint camera-laser calibration, the
virtual space (obstacle outlines, configuration space, free arcs) and the infrared node."""
