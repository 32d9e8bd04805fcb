# Parameters of the wrong type: a string for a float, a list for an int.
format: 1
trees:
  t:
    Retry:
      attempts: [1, 2]
      child:
        Grasp: {normal_force_n: "strong"}
