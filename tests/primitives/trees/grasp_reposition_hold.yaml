# Test tree (tests/primitives/test_primitives.py): grasp, then carry to the goal and hold it there.
format: 1
main: grasp_and_hold
description: "Test: Grasp then Reposition(hold: true) to the goal."
trees:
  grasp_and_hold:
    Sequence:
      name: grasp and hold at the goal
      memory: true
      children:
        - Grasp:
            purpose: carry
            fingers: three
        - Reposition:
            target: "{goal_pose}"
            hold: true
