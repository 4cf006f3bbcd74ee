# expect: 9:14: tests.mapping.length_unit.value: length_unit.value 800 mm is below the L_U computed from robot.width: 1000 mm
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: L_U decreased
tests:
  mapping:
    length_unit:
      value: 800 mm
      reason: smaller hall
