# yaml-language-server: $schema=../schema/plan.schema.json
isoplan: 1
standard: ISO 18646-2:2024
include: [labs/hall-a.yaml, robots/courier-x.yaml]
name: Courier X - clause 7 obstacle avoidance (CI size)
description: The single and slalom layouts with rated load, 2 trials each.
tests:
  obstacle_avoidance:
    layouts: [single, slalom]
    loads: [rated]
    trials: 2
