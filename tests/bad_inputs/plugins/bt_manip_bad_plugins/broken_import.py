"""A plugin module that raises while being imported (e.g. a missing native dependency)."""

raise RuntimeError("simulated import failure: libfoo.so not found")
