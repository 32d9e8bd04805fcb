format: 1
trees: [Grasp, Reposition]
