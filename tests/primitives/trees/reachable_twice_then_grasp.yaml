# Test tree (tests/primitives/test_primitives.py): the same GraspReachable twice in one tick (as
# the level-4 tree asks it), then the Grasp; one search answers all three.
format: 1
main: reachable_twice_then_grasp
description: "Test: GraspReachable twice (fingers: three), then Grasp(purpose: carry, fingers: three)."
trees:
  reachable_twice_then_grasp:
    Sequence:
      name: check twice then grasp
      memory: true
      children:
        - GraspReachable:
            name: first check
            fingers: three
        - GraspReachable:
            name: second check
            fingers: three
        - Grasp:
            name: grasp_only
            purpose: carry
            fingers: three
