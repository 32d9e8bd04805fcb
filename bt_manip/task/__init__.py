"""The RRC 2020 Phase 3 task: the cuboid, the levels, goal sampling, the official cost and goal
files.
"""
