# Stock tree for level 2 (goal (0, 0, 0.06): lift and hold at the centre). Orientation is not scored.
# Draft shape (the lead refines it): grasp, then carry to the goal and hold it there; the carry
# is guarded by ObjectGrasped every tick, and a drop restarts grasp-and-carry (up to 3 runs).
format: 1
main: level2
description: "Level 2: grasp, carry to the goal and hold; re-grasp after a drop."
trees:
  level2:
    Retry:
      name: recover from drops
      attempts: 3
      child:
        Subtree: grasp_and_carry

  grasp_and_carry:
    Sequence:
      name: grasp and carry
      memory: true
      children:
        - Grasp
        - Sequence:
            name: carry while grasped
            memory: false          # reactive: ObjectGrasped is re-checked every tick
            children:
              - ObjectGrasped
              - Reposition:
                  target: "{goal_pose}"
                  hold: true
