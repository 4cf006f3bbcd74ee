# expect: 8:21: tests.pose.averaging_time: '0.5 m' is a length, expected a duration (units: ms, s, min, h)
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: wrong dimension
tests:
  pose:
    averaging_time: 0.5 m
