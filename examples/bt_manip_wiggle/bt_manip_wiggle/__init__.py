"""Example bt_manip plugin: the ``Wiggle`` primitive (see ``wiggle.py``) and the ``wiggle`` tree
(``wiggle.yaml``), both registered through entry points."""
