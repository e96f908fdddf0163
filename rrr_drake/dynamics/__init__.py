"""Kinematics and dynamics: IK, FK, the screw Jacobian, inverse dynamics, drive torques."""
