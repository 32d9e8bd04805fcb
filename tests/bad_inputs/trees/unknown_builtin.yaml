format: 1
trees:
  t:
    Sequense:
      children: [Grasp]
