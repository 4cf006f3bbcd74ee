# yaml-language-server: $schema=../schema/plan.schema.json
isoplan: 1
standard: ISO 18646-2:2024
include: [labs/hall-a.yaml, robots/courier-x.yaml]
name: Courier X - clause 5 pose characteristics (CI size)
description: >
  Two of the six pose configurations with the lower-bound 10 trials each, for quick
  end-to-end runs. Delete configurations and trials for the full clause 5 test (6 x 30).
deviations:
  - rule: 5.3-trials
    what: 10 trials per configuration instead of the [default] 30
    reason: CI-sized plan
tests:
  pose:
    trials: 10
    configurations:
      - {path: straight, load: rated}
      - {path: rectangular, direction: ccw, load: none}
    accept:
      position_accuracy: "< 50 mm"
