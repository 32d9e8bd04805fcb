# Stock tree for level 4 (goal: random xy, z in [0.0424, 0.10] m, random orientation; the
# direction of the cuboid's long axis is scored).
# Draft shape (the lead refines it): while the long axis' yaw is more than 45 deg off, grasp and
# turn on the table by <= 45 deg (up to 4 turns); if that fails or takes too long, carry anyway.
# Then grasp and carry to the goal pose as in levels 1-3, re-grasping after a drop.
format: 1
main: level4
description: "Level 4: turn on the table until the yaw is within 45 deg, then grasp and carry."
trees:
  level4:
    Sequence:
      memory: true
      children:
        - ForceSuccess:
            name: align yaw (best effort)
            child:
              Timeout:
                duration_s: 40.0
                child:
                  Retry:
                    name: turn until aligned
                    attempts: 5
                    child:
                      Sequence:
                        memory: true
                        children:
                          - Selector:
                              memory: true
                              children:
                                - YawAligned
                                - Sequence:
                                    name: turn once
                                    memory: true
                                    children:
                                      - Grasp
                                      - Rotate45
                          - YawAligned
        - Retry:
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
