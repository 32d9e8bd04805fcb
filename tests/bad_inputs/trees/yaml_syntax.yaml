format: 1
trees:
  t:
    Sequence: {children: [Grasp, Reposition
