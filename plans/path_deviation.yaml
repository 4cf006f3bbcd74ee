# yaml-language-server: $schema=../schema/plan.schema.json
isoplan: 1
standard: ISO 18646-2:2024
include: [labs/hall-a.yaml, robots/courier-x.yaml]
name: Courier X - clause 8 path deviation (CI size)
description: The rectangular path in both directions with rated load, 2 trials each.
tests:
  path_deviation:
    paths: rectangular
    directions: [ccw, cw]
    loads: rated
    trials: 2
