"""Adapters to real robots (imported only when asked: their software is not on PyPI)."""
