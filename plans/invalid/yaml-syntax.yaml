# expect: 8:10: YAML syntax error: did not find expected ',' or '}' (while parsing a flow mapping)
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: broken indentation
tests:
  pose: {trials: 30
  mapping: {}
