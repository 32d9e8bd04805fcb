# WallRoll alone: roll a cuboid lying against the arena wall one quarter turn inwards.
format: 1
main: wall_roll
trees:
  wall_roll:
    WallRoll: {}
