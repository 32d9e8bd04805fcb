"""The ``bt-manip`` console script."""
