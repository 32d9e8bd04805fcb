# Stock tree for level 4 (goal: random xy, z in [0.0424, 0.10] m, random orientation; the
# direction of the cuboid's long axis is scored, its sign included).
#
# 0. Where to carry: the goal, or, where no three-finger pinch can hold the cuboid at the goal
#    pose (far out and high), the cheapest pose a pinch holds within 9 mm inwards, 8 mm lower
#    or higher and 12 deg of long-axis tilt (still at the goal by the 1 cm / 15 deg criterion),
#    else the nearest pose up to 3 cm straight inwards that one can hold ("carry_goal"; steps 1
#    and 3 plan and carry to it). For such a goal, each later cycle (the last one did not end
#    holding the cuboid) looks 5 mm further in, up to 5 cm more, unless a carry has reached the
#    carry goal (a knock ended the cycle, not the reach).
# Then one *attempt*, steps 1-3, up to 4 attempts per cycle:
# 1. If no three-finger pinch (paired tips 2 or 3 cm out) can take the cuboid from where it lies
#    to the carry goal, carry it to a staging spot near the centre first (two fingers if need
#    be), put it down and let go; if no grasp reaches it at all (one finger can), push it 6 cm
#    towards the centre.
# 2. If a three-finger pinch (2 or 3 cm pair) carries the cuboid from where it lies to the goal,
#    skip to step 3: the carry turns it in the air. Otherwise turn it on the table, grasp +
#    Rotate45 (<= 45 deg each, released in between), until the long axis' yaw is within 10 deg
#    of the goal's table projection (best effort, at most 6 turns / 40 s). In every attempt, so
#    a cuboid dropped, or pushed back from a staging relay no grasp reaches, is turned too.
# 3. Grasp with three fingers, carry to the goal while tilting the long axis onto the goal's at a
#    safe height, and hold with camera-pose feedback. A drop, or the cuboid turning in the grasp
#    (long axis 34 deg off the commanded one for 0.5 s: it lets go), starts the next attempt.
# The tree never gives up: a Repeat(-1) runs these steps as one *cycle* after another until the
# episode ends; a cycle never fails (ForceSuccess). When a cycle's 4 attempts are spent, it
# waits 0.5 s holding what it has and starts again from the state it finds, with fresh budgets.
# Since the root never returns, an episode ends with the tree RUNNING.
format: 1
main: level4
description: "Level 4: stage if out of reach; unless a pinch carries it as it lies, turn on the table until the yaw is within 10 deg; then grasp, carry and tilt to the goal; never gives up."
trees:
  level4:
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
                  Subtree: stage_turn_carry
            - Wait:
                name: hold and re-read
                duration_s: 0.5

  stage_turn_carry:
    Sequence:
      name: stage, turn, carry
      memory: true
      children:
        - HoldableGoal:     # carry_goal: the goal, or up to 3 cm inwards where no pinch holds it
            near_shift_m: 0.009        # first the 24 cheapest poses within 9 mm inwards,
            near_height_m: 0.008       # 8 mm lower or higher,
            near_tilt_rad: 0.21        # 12 deg of long-axis tilt
            shift_per_cycle_m: 0.005   # such a goal: 5 mm further in per cycle that did not hold
        - Retry:
            name: recover from drops
            attempts: 4
            child:
              Subtree: grasp_and_carry

  grasp_and_carry:
    Sequence:
      name: grasp and carry
      memory: true
      children:
        - ForceSuccess:
            name: within reach (best effort)
            child:
              Subtree: bring_within_reach
        - ForceSuccess:
            name: align yaw (best effort)
            child:
              Subtree: align_yaw
        - Selector:
            name: grasp for the carry
            memory: true
            children:
              - Grasp:
                  purpose: carry
                  fingers: three
                  goal: "{carry_goal}"
              - Grasp:
                  name: Grasp wide
                  purpose: carry
                  fingers: three
                  goal: "{carry_goal}"
                  pair_offset_m: 0.03   # the pair 3 cm out: holds tilts at the goal that 2 cm cannot
        - Sequence:
            name: carry while grasped
            memory: false          # reactive: ObjectGrasped is re-checked every tick
            children:
              - ObjectGrasped
              - Reposition:
                  target: "{carry_goal}"
                  hold: true
                  slip_angle_rad: 0.6   # turned in the grasp: let go, grasp again

  align_yaw:
    Selector:
      name: carry as it lies or turn
      memory: true
      children:
        - GraspReachable:   # the carry turns it in the air (the Grasp reuses this plan)
            name: carries as it lies
            fingers: three
            goal: "{carry_goal}"
        - GraspReachable:
            name: carries as it lies wide
            fingers: three
            goal: "{carry_goal}"
            pair_offset_m: 0.03   # as "Grasp wide"
        - Timeout:
            duration_s: 40.0
            child:
              Retry:
                name: turn until aligned
                attempts: 6
                child:
                  Sequence:
                    memory: true
                    children:
                      - Selector:
                          memory: true
                          children:
                            - YawAligned:
                                tolerance_rad: 0.1745
                            - Sequence:
                                name: turn once
                                memory: true
                                children:
                                  - Grasp:
                                      purpose: rotate
                                      fingers: three
                                  - Rotate45
                      - YawAligned:
                          tolerance_rad: 0.1745

  bring_within_reach:
    Selector:
      name: within reach
      memory: true
      children:
        - GraspReachable:
            fingers: three
            goal: "{carry_goal}"
        - GraspReachable:
            name: GraspReachable wide
            fingers: three
            goal: "{carry_goal}"
            pair_offset_m: 0.03   # as "Grasp wide": the carry falls back on it
        - Sequence:
            name: stage near the centre
            memory: true
            children:
              - Grasp:
                  purpose: stage
                  fingers: auto
                  goal: "{carry_goal}"
                  onward_pair_offset_m: 0.03   # a spot from where "Grasp wide" carries counts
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
