# Stock tree for level 2 (goal (0, 0, 0.06) m). Orientation is not scored.
#
# 1. If no single grasp can take the cuboid from where it lies to the goal (fingertip reach is
#    smallest near the arena edge), carry it to a staging spot near the centre, put it down and
#    let go; if no grasp reaches it at all (one finger can), push it 6 cm towards the centre.
# 2. Grasp (three-finger pinch, two-finger antipodal if three cannot reach), then carry it to the
#    goal and hold it there to the end, with camera-pose feedback.
# The carry is guarded by ObjectGrasped every tick; a drop fails the attempt and Retry starts
# again from step 1 with a fresh grasp (up to 4 attempts).
format: 1
main: level2
description: "Level 2: stage if out of reach, grasp, carry to the goal and hold; re-grasp after a drop."
trees:
  level2:
    Retry:
      name: recover from drops
      attempts: 4
      child:
        Subtree: grasp_and_carry

  grasp_and_carry:
    Sequence:
      name: grasp and carry
      memory: true
      children:
        - Subtree: bring_within_reach
        - Grasp:
            purpose: carry
            fingers: auto
        - Sequence:
            name: carry while grasped
            memory: false          # reactive: ObjectGrasped is re-checked every tick
            children:
              - ObjectGrasped
              - Reposition:
                  target: "{goal_pose}"
                  hold: true

  bring_within_reach:
    Selector:
      name: within reach
      memory: true
      children:
        - GraspReachable:
            fingers: auto
        - Sequence:
            name: stage near the centre
            memory: true
            children:
              - Grasp:
                  purpose: stage
                  fingers: auto
              - Reposition:
                  target: "{staging_pose}"
                  hold: false
                  orient: target
                  position_tolerance_m: 0.01
              - Release
        - Push
