"""The 1 kHz control stack: robot constants, kinematics and their compiled kernels, the
impedance law, contact forces (QP), trajectories (Ruckig), pose estimation and the fingertip
command contract.

It knows no tree.
"""
