# expect: 9:10: robot.width: 620 has no unit: write a length with one of mm, cm, m, km
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml]
name: bare number
robot:
  model: X
  firmware: "1"
  width: 620
  length: 780 mm
  height: 1.1 m
  rated_speed: 1 m/s
  rated_load: 40 kg
  mass: 85 kg
tests: {mapping: {}}
