# 12 trees, each inserting the next four times: 4^12 nodes once the subtrees are inserted.
format: 1
main: t0
trees:
  t0:
    Sequence:
      memory: true
      children: [{Subtree: t1}, {Subtree: t1}, {Subtree: t1}, {Subtree: t1}]
  t1:
    Sequence:
      memory: true
      children: [{Subtree: t2}, {Subtree: t2}, {Subtree: t2}, {Subtree: t2}]
  t2:
    Sequence:
      memory: true
      children: [{Subtree: t3}, {Subtree: t3}, {Subtree: t3}, {Subtree: t3}]
  t3:
    Sequence:
      memory: true
      children: [{Subtree: t4}, {Subtree: t4}, {Subtree: t4}, {Subtree: t4}]
  t4:
    Sequence:
      memory: true
      children: [{Subtree: t5}, {Subtree: t5}, {Subtree: t5}, {Subtree: t5}]
  t5:
    Sequence:
      memory: true
      children: [{Subtree: t6}, {Subtree: t6}, {Subtree: t6}, {Subtree: t6}]
  t6:
    Sequence:
      memory: true
      children: [{Subtree: t7}, {Subtree: t7}, {Subtree: t7}, {Subtree: t7}]
  t7:
    Sequence:
      memory: true
      children: [{Subtree: t8}, {Subtree: t8}, {Subtree: t8}, {Subtree: t8}]
  t8:
    Sequence:
      memory: true
      children: [{Subtree: t9}, {Subtree: t9}, {Subtree: t9}, {Subtree: t9}]
  t9:
    Sequence:
      memory: true
      children: [{Subtree: t10}, {Subtree: t10}, {Subtree: t10}, {Subtree: t10}]
  t10:
    Sequence:
      memory: true
      children: [{Subtree: t11}, {Subtree: t11}, {Subtree: t11}, {Subtree: t11}]
  t11:
    Sequence:
      memory: true
      children: [{Subtree: t12}, {Subtree: t12}, {Subtree: t12}, {Subtree: t12}]
  t12: Release
