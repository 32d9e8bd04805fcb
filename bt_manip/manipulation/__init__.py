"""The object library primitives share: grasp geometry and planning, collision checks and the
held-object command. Public: plugins use it like the stock primitives.
"""
