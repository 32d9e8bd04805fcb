# A tree using the plugin primitive Wiggle next to built-ins: two wiggles, at most 5 s.
#   bt-manip validate wiggle   (after pip install -e .; the bt_manip.trees entry point names it)
format: 1
main: wiggle
trees:
  wiggle:
    Timeout:
      duration_s: 5.0
      child:
        Repeat:
          count: 2
          child:
            Wiggle:
              radius_m: 0.005
              period_s: 0.5
