"""The tree framework: manifests, primitive base classes, registry, tree specs and their
YAML format, validation, building, the runner, context, clock, events and display.

It knows no robot and no primitive.
"""
