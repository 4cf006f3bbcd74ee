# expect: 8:13: tests.pose.paths[0]: Input should be 'straight', 'rectangular' or 'composite' (got 'circle')
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: unknown path
tests:
  pose:
    paths: [circle]
