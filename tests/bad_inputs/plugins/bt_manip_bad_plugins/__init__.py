"""Deliberately broken plugins: one fails to import, one raises while running.

Not installed: tests put ``tests/bad_inputs/plugins`` on ``sys.path`` (or ``PYTHONPATH``), where
the ``bt_manip_bad_plugins-0.1.dist-info`` folder declares the two entry points.
"""
