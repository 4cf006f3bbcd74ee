# expect: 7:50: facility.surface.friction_coefficient: Input should be less than or equal to 3 (got 7)
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: out of range
facility:
  surface: {material: ice, friction_coefficient: 7}
tests: {mapping: {}}
