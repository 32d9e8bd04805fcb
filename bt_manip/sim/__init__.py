"""The simulated TriFingerPro: the pybullet platform, the camera model and fault injection.

It knows no tree.
"""
