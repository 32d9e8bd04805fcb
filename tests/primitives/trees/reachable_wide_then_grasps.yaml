# Test tree (tests/primitives/test_primitives.py): GraspReachable with the pair 3 cm out, a Grasp
# of the 2 cm geometry that cannot take its plan (and gives up at once), then the 3 cm Grasp,
# which takes it.
format: 1
main: reachable_wide_then_grasps
description: "Test: GraspReachable(pair 3 cm), Grasp(pair 2 cm, times out), Grasp(pair 3 cm)."
trees:
  reachable_wide_then_grasps:
    Sequence:
      name: check then grasp
      memory: true
      children:
        - GraspReachable:
            fingers: three
            pair_offset_m: 0.03
        - ForceSuccess:
            child:
              Grasp:
                name: narrow
                purpose: carry
                fingers: three
                timeout_s: 0.1
        - Grasp:
            name: grasp_only
            purpose: carry
            fingers: three
            pair_offset_m: 0.03
