"""bt_manip: behaviour trees for dexterous manipulation on the TriFingerPro.

The package is import-light: heavy modules (pybullet, pinocchio, proxsuite) load only when the
submodule that needs them is imported.
"""

__version__ = "0.1.0"
