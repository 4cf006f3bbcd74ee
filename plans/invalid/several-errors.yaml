# expect: 10:5: tests.pose.pathz: unknown key 'pathz'; did you mean 'paths'?
# expect: 11:13: tests.pose.trials: Input should be greater than or equal to 1 (got 0)
# expect: 13:19: tests.mapping.route_offset: '1' has no unit: write a length with one of mm, cm, m, km, L_U
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: several errors at once
tests:
  pose:
    pathz: [straight]
    trials: 0
  mapping:
    route_offset: "1"
