# 60 trees, each inserting the next under an Inverter: 121 levels once inserted.
format: 1
main: t0
trees:
  t0:
    Inverter:
      child: {Subtree: t1}
  t1:
    Inverter:
      child: {Subtree: t2}
  t2:
    Inverter:
      child: {Subtree: t3}
  t3:
    Inverter:
      child: {Subtree: t4}
  t4:
    Inverter:
      child: {Subtree: t5}
  t5:
    Inverter:
      child: {Subtree: t6}
  t6:
    Inverter:
      child: {Subtree: t7}
  t7:
    Inverter:
      child: {Subtree: t8}
  t8:
    Inverter:
      child: {Subtree: t9}
  t9:
    Inverter:
      child: {Subtree: t10}
  t10:
    Inverter:
      child: {Subtree: t11}
  t11:
    Inverter:
      child: {Subtree: t12}
  t12:
    Inverter:
      child: {Subtree: t13}
  t13:
    Inverter:
      child: {Subtree: t14}
  t14:
    Inverter:
      child: {Subtree: t15}
  t15:
    Inverter:
      child: {Subtree: t16}
  t16:
    Inverter:
      child: {Subtree: t17}
  t17:
    Inverter:
      child: {Subtree: t18}
  t18:
    Inverter:
      child: {Subtree: t19}
  t19:
    Inverter:
      child: {Subtree: t20}
  t20:
    Inverter:
      child: {Subtree: t21}
  t21:
    Inverter:
      child: {Subtree: t22}
  t22:
    Inverter:
      child: {Subtree: t23}
  t23:
    Inverter:
      child: {Subtree: t24}
  t24:
    Inverter:
      child: {Subtree: t25}
  t25:
    Inverter:
      child: {Subtree: t26}
  t26:
    Inverter:
      child: {Subtree: t27}
  t27:
    Inverter:
      child: {Subtree: t28}
  t28:
    Inverter:
      child: {Subtree: t29}
  t29:
    Inverter:
      child: {Subtree: t30}
  t30:
    Inverter:
      child: {Subtree: t31}
  t31:
    Inverter:
      child: {Subtree: t32}
  t32:
    Inverter:
      child: {Subtree: t33}
  t33:
    Inverter:
      child: {Subtree: t34}
  t34:
    Inverter:
      child: {Subtree: t35}
  t35:
    Inverter:
      child: {Subtree: t36}
  t36:
    Inverter:
      child: {Subtree: t37}
  t37:
    Inverter:
      child: {Subtree: t38}
  t38:
    Inverter:
      child: {Subtree: t39}
  t39:
    Inverter:
      child: {Subtree: t40}
  t40:
    Inverter:
      child: {Subtree: t41}
  t41:
    Inverter:
      child: {Subtree: t42}
  t42:
    Inverter:
      child: {Subtree: t43}
  t43:
    Inverter:
      child: {Subtree: t44}
  t44:
    Inverter:
      child: {Subtree: t45}
  t45:
    Inverter:
      child: {Subtree: t46}
  t46:
    Inverter:
      child: {Subtree: t47}
  t47:
    Inverter:
      child: {Subtree: t48}
  t48:
    Inverter:
      child: {Subtree: t49}
  t49:
    Inverter:
      child: {Subtree: t50}
  t50:
    Inverter:
      child: {Subtree: t51}
  t51:
    Inverter:
      child: {Subtree: t52}
  t52:
    Inverter:
      child: {Subtree: t53}
  t53:
    Inverter:
      child: {Subtree: t54}
  t54:
    Inverter:
      child: {Subtree: t55}
  t55:
    Inverter:
      child: {Subtree: t56}
  t56:
    Inverter:
      child: {Subtree: t57}
  t57:
    Inverter:
      child: {Subtree: t58}
  t58:
    Inverter:
      child: {Subtree: t59}
  t59:
    Inverter:
      child: {Subtree: t60}
  t60: Release
