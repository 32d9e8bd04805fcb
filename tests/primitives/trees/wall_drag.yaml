# WallDrag alone: pinch a cuboid lying against the arena wall by its end faces, drag it inwards.
format: 1
main: wall_drag
trees:
  wall_drag:
    WallDrag:
      distance_m: 0.05
