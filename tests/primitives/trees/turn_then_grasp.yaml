# Test tree (tests/primitives/test_primitives.py): grasp for a turn, one Rotate45 (turn, set down,
# release, retreat only to 3 cm), then a second Grasp that starts with the tips low beside the
# cuboid.
format: 1
main: turn_then_grasp
description: "Test: Grasp(purpose: rotate), Rotate45, then Grasp(purpose: carry) again."
trees:
  turn_then_grasp:
    Sequence:
      name: turn then grasp
      memory: true
      children:
        - Grasp:
            name: first grasp
            purpose: rotate
            fingers: three
        - Rotate45:
            retreat_height_m: 0.03
        - Grasp:
            name: regrasp
            purpose: carry
            fingers: three
