# Uses a plugin primitive that raises in on_running (tests/bad_inputs/plugins).
format: 1
trees:
  raising:
    Sequence:
      memory: true
      children:
        - RaisesInUpdate
