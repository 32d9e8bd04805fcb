"""Installed test support: fakes for tests without the simulator and the control-stack harness."""
