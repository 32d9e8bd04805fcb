"""Stock per-level trees of bt_manip, installed as ``bt_manip.trees`` (package data)."""
