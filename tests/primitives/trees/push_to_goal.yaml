# Push towards the goal until the cuboid lies within 3 mm of it (xy), at most 8 pushes.
format: 1
main: push_to_goal
trees:
  push_to_goal:
    Retry:
      attempts: 8
      child:
        Sequence:
          memory: true
          children:
            - Push:
                towards: goal
            - ObjectAtGoal:
                xy_tolerance_m: 0.003
                z_tolerance_m: 0.004
