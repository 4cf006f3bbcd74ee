# expect: 8:28: facility.landmarks[0].x: '2 L_U': L_U-relative lengths are allowed only inside tests.<clause>; use mm, cm, m, km
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml, ../robots/courier-x.yaml]
name: L_U outside a test
facility:
  landmarks:
    - {type: reflector, x: 2 L_U, y: 0 m}
tests: {mapping: {}}
