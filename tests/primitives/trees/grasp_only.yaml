# Test tree (tests/primitives/test_primitives.py): one three-finger Grasp and nothing else. Its reach check
# uses the carry to the episode's goal (purpose: carry).
format: 1
main: grasp_only
description: "Test: a three-finger Grasp alone."
trees:
  grasp_only:
    Grasp:
      purpose: carry
      fingers: three
