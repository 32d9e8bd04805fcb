"""Example 2: build a tree in Python with the builder, validate it, run it.

The builder makes the same ``TreeSpec`` a YAML file does, so everything that works on files
(validation with node paths, ``bt-manip show``, writing it back as YAML) works on it too.

Run::

    python examples/02_tree_in_python.py --level 3 --seed 1 --duration 30
"""

from __future__ import annotations

import argparse

from bt_manip import default_registry, run_episode
from bt_manip.framework.spec import P, selector, sequence, tree
from bt_manip.framework.spec_yaml import dumps
from bt_manip.framework.validation import validate


def grasp_and_carry() -> object:
    """Grasp with three fingers, falling back to two; carry to the goal and hold it there."""
    return tree(
        "grasp_and_carry",
        sequence(
            selector(
                P.Grasp(purpose="carry", fingers="three"),
                P.Grasp(purpose="carry", fingers="two", name="two-finger grasp"),
                memory=True,
                name="grasp",
            ),
            P.Reposition(target="{goal_pose}", hold=True),
            memory=True,
            name="grasp then carry",
        ),
    )


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=3, choices=(1, 2, 3, 4))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds")
    args = parser.parse_args(argv)
    spec = grasp_and_carry()
    issues = validate(spec, default_registry())
    if issues:
        raise SystemExit("\n".join(str(issue) for issue in issues))
    print(dumps(spec))  # the same tree as YAML
    result = run_episode(level=args.level, seed=args.seed, duration_s=args.duration, tree=spec)
    print(f"score {result.score:.0f}, tree {result.tree_status}")
    return result.score


if __name__ == "__main__":
    main()
