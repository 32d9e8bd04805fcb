# Stock tree for level 3 (goal random xy, z in [0.01, 0.10] m). Orientation is not scored.
#
# The tree never gives up: a Repeat(-1) runs one *cycle* after another until the episode ends,
# and a cycle never fails (ForceSuccess). Each cycle re-reads the state and tries, in order:
#   1. up to 3 attempts of *grasp and carry* (three-finger pinch, two-finger if three cannot
#      reach): bring it within reach (stage near the centre, relay, push from the edge, or pull
#      it off the wall), grasp, carry to the goal and hold it there;
#   2. up to 2 attempts with a two-finger antipodal pinch;
#   3. then it waits 0.5 s, holding what it has, and starts the next cycle with fresh budgets.
# Every attempt budget is a Retry, re-armed when its cycle starts again. Since the root never
# returns, an episode ends with the tree RUNNING (holding at the goal, or watching).
format: 1
main: level3
description: "Level 3: stage if out of reach, grasp, carry to the goal and hold; re-grasp after a drop; never gives up."
trees:
  level3:
    Repeat:
      name: keep trying until the episode ends
      count: -1
      child:
        Sequence:
          name: one cycle
          memory: true
          children:
            - ForceSuccess:
                name: never fail a cycle
                child:
                  Selector:
                    name: strategies
                    memory: true
                    children:
                      - Retry:
                          name: grasp and carry (3 attempts)
                          attempts: 3
                          child:
                            Subtree: grasp_and_carry
                      - Retry:
                          name: two-finger carry (2 attempts)
                          attempts: 2
                          child:
                            Subtree: two_finger_carry
            - Wait:
                name: hold and re-read
                duration_s: 0.5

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

  two_finger_carry:
    Sequence:
      name: two-finger grasp and carry
      memory: true
      children:
        - ForceSuccess:
            name: within reach (best effort)
            child:
              Subtree: bring_within_reach
        - Grasp:
            purpose: carry
            fingers: two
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
        - Subtree: off_the_wall

  off_the_wall:
    Selector:
      name: off the wall
      memory: true
      children:
        - WallDrag
        - WallRoll
