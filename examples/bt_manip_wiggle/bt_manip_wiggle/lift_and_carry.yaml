# The plugin's LiftAndPresent between stock Grasp and Reposition: grasp (checking that the grasp
# reaches the lift and the carry from the lifted pose), lift to 8 cm, hold 1 s, check the height,
# carry to the goal and hold it there.
#   bt-manip validate lift_and_carry   (after pip install -e examples/bt_manip_wiggle)
format: 1
main: lift_and_carry
trees:
  lift_and_carry:
    Sequence:
      name: lift then carry
      memory: true
      children:
        - Grasp:
            purpose: carry
            reach_offset_m: [0.0, 0.0, 0.07]
        - LiftAndPresent:
            height_m: 0.08
            hold_s: 1.0
        - CuboidAbove:
            height_m: 0.07
        - Reposition:
            target: "{goal_pose}"
            hold: true
