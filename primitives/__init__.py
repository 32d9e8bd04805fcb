"""Stock primitives of bt_manip, installed as ``bt_manip.primitives``."""
