# Test tree (tests/primitives/test_primitives.py): GraspReachable, then the Grasp it decided for;
# the Grasp takes the condition's plan (reachable_carry) instead of searching again.
format: 1
main: reachable_then_grasp
description: "Test: GraspReachable(fingers: three), then Grasp(purpose: carry, fingers: three)."
trees:
  reachable_then_grasp:
    Sequence:
      name: check then grasp
      memory: true
      children:
        - GraspReachable:
            fingers: three
        - Grasp:
            name: grasp_only
            purpose: carry
            fingers: three
