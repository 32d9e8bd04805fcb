# Stock tree for level 1 (goal on the table: random xy, z = 0.01 m). Orientation is not scored.
#
# The tree never gives up: a Repeat(-1) runs one *cycle* after another until the episode ends,
# and a cycle never fails (ForceSuccess). Each cycle re-reads the state and tries, in order:
#   0. nothing, if the cuboid already lies within 3 mm (xy) / 4 mm (z) of the goal: the tree
#      watches it (a cycle every 0.5 s) and puts it back if it was knocked away or has crept
#      (in the simulator a cuboid resting on the table slides slowly; docs/results.md); once
#      at the goal, it must be seen out of tolerance for 1 s (three checks in a row) before it
#      counts, so camera noise alone does not trigger a re-place;
#   1. if the cuboid lies within 3 cm of the goal and no grasp can carry it there (a goal far
#      out, where a pinch cannot get round the cuboid), up to 4 pushes towards the goal;
#   2. up to 3 attempts of *grasp and carry* (three-finger pinch, two-finger if three cannot
#      reach): bring it within reach (stage near the centre, relay, push from the edge, or pull
#      it off the wall), grasp, carry to the goal and let go there (the carry turns the
#      long axis onto the nearest world axis, where the simulated cuboid creeps least);
#   3. up to 2 attempts with a two-finger antipodal pinch;
#   4. up to 8 pushes towards the goal, each along the face that points at it best (one finger
#      reaches behind the cuboid where no pinch reaches round it);
#   5. then it waits 0.5 s, holding what it has, and starts the next cycle with fresh budgets.
# Every attempt budget is a Retry, re-armed when its cycle starts again. Since the root never
# returns, an episode ends with the tree RUNNING (watching the cuboid).
format: 1
main: level1
description: "Level 1: stage if out of reach, grasp, carry to the goal, put it down and let go (push it there where no grasp reaches); watch and put it back if it moves; never gives up."
trees:
  level1:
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
                      - ObjectAtGoal:
                          name: already at the goal
                          xy_tolerance_m: 0.003
                          z_tolerance_m: 0.004
                          confirm_s: 1.0
                      - Sequence:
                          name: nudge where no carry reaches
                          memory: true
                          children:
                            - ObjectAtGoal:
                                name: within 3 cm of the goal
                                xy_tolerance_m: 0.03
                                z_tolerance_m: 0.004
                            - Inverter:
                                name: no carry reaches the goal
                                child:
                                  GraspReachable:
                                    fingers: auto
                            - Retry:
                                name: nudge (4 pushes)
                                attempts: 4
                                child:
                                  Subtree: push_to_goal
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
                      - Retry:
                          name: push to the goal (8 pushes)
                          attempts: 8
                          child:
                            Subtree: push_to_goal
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
                  hold: false
                  position_tolerance_m: 0.0015
                  timeout_s: 4.0
        - Release:
            release_distance_m: 0.02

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
                  hold: false
                  position_tolerance_m: 0.0015
                  timeout_s: 4.0
        - Release:
            release_distance_m: 0.02

  push_to_goal:
    Sequence:
      name: push once, then look
      memory: true
      children:
        - Push:
            towards: goal
        - ObjectAtGoal:
            xy_tolerance_m: 0.003
            z_tolerance_m: 0.004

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
