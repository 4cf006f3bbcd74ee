# expect: 8:3: tests.pose: duplicate key 'pose'
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: duplicate key
tests:
  pose: {}
  pose: {trials: 10}
