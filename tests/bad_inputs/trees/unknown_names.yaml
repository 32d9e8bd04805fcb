# A misspelt primitive and an unknown parameter name.
format: 1
trees:
  t:
    Sequence:
      memory: true
      children:
        - Grasp: {squeeze: 0.5}
        - Repositon
