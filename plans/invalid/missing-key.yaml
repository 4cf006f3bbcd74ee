# expect: 5:8: robot.rated_load: missing required key 'rated_load'
isoplan: 1
standard: ISO 18646-2:2024
include: [../labs/hall-a.yaml]
robot: {model: X, firmware: "1", width: 620 mm, length: 780 mm, height: 1.1 m, rated_speed: 1 m/s, mass: 85 kg}
name: missing key
tests: {mapping: {}}
