# Push alone, towards the arena centre (the default).
format: 1
main: push_centre
trees:
  push_centre:
    Push: {}
