# Stock tree for level 1 (goal on the table: random xy, z = 0.01 m). Orientation is not scored.
#
# 1. If no single grasp can take the cuboid from where it lies to the goal (fingertip reach is
#    smallest near the arena edge), carry it to a staging spot near the centre, put it down and
#    let go; if no grasp reaches it at all (one finger can), push it 6 cm towards the centre.
# 2. Grasp (three-finger pinch, two-finger antipodal if three cannot reach), carry it to the goal
#    with camera-pose feedback until the estimate is within 1.5 mm, put it down there and let go:
#    the table then holds it flat at exactly z = 0.01 m (a grasp can leave it tilted by a mm).
# The carry is guarded by ObjectGrasped every tick; a drop fails the attempt and Retry starts
# again from step 1 with a fresh grasp (up to 4 attempts).
format: 1
main: level1
description: "Level 1: stage if out of reach, grasp, carry to the goal, put it down and let go; re-grasp after a drop."
trees:
  level1:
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
                  hold: false
                  position_tolerance_m: 0.0015
                  timeout_s: 4.0
        - Release:
            release_distance_m: 0.02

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
