# Robot fragment: the Courier X of plans/full.yaml with its readiness, preparations and the
# conditions of hall A. Included by the per-clause plans.
robot:
  model: Courier X
  serial: CX-0042
  firmware: 2.4.1
  width: 620 mm
  length: 780 mm
  height: 1.1 m
  rated_speed: 1.0 m/s
  rated_load: 40 kg
  mass: 85 kg
readiness: {assembled: true, fully_charged: true, operational: true}
preparations:
  - Charge the battery to 100 % and boot the robot (manufacturer's start-up procedure).
  - Load the facility map and localise the robot at P0.
conditions: {profile: indoor, temperature: 22 degC, humidity: 45 %, illumination: 450 lx}
defaults: {seed: 7, order: grouped}
