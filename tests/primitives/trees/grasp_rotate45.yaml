# Test tree (tests/primitives/test_primitives.py): grasp for a turn, then one Rotate45 (turn, set down,
# release, retreat).
format: 1
main: grasp_and_turn
description: "Test: Grasp(purpose: rotate, fingers: three) then one Rotate45."
trees:
  grasp_and_turn:
    Sequence:
      name: grasp and turn once
      memory: true
      children:
        - Grasp:
            purpose: rotate
            fingers: three
        - Rotate45
