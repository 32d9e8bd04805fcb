# SafeLoader constructs no Python objects: the tag is refused, nothing is run.
format: 1
trees:
  t:
    Grasp:
      normal_force_n: !!python/object/apply:os.system ["echo pwned"]
