# expect: 8:13: tests.pose.trials: Input should be a valid integer, unable to parse string as an integer (got 'many')
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: wrong type
tests:
  pose:
    trials: many
