"""Example bt_manip plugin: the ``Wiggle`` primitive (see ``wiggle.py``)."""
