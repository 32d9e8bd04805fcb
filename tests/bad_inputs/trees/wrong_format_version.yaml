format: 7
trees:
  t: Grasp
