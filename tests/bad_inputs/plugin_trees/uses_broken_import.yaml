# Uses a plugin whose module raises on import (tests/bad_inputs/plugins).
format: 1
trees:
  broken:
    Sequence:
      memory: true
      children:
        - RaisesOnImport
