# expect: 8:5: tests.pose.pathz: unknown key 'pathz'; did you mean 'paths'?
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: misspelled key
tests:
  pose:
    pathz: [straight]
