# Stock tree for level 1 (goal on the table: random xy, z = 0.01 m). Orientation is not scored.
# Draft shape (the lead refines it): grasp, then carry to the goal and hold it there; the carry
# is guarded by ObjectGrasped every tick, and a drop restarts grasp-and-carry (up to 3 runs).
format: 1
main: level1
description: "Level 1: grasp, carry to the goal and hold; re-grasp after a drop."
trees:
  level1:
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
