# Facility fragment of test hall A (include it from a plan: `include: [labs/hall-a.yaml]`).
# Measurement system, external equipment (landmarks) and travel surface, ISO 18646-2 4.3,
# 4.6 and 5.3. Poses are in the facility frame F: P0 at the origin, heading +x.
facility:
  site: Hall A, test lab
  measurement:
    type: motion capture
    model: OptiTrack PrimeX 22 (12 cameras)
    position_accuracy: 1 mm
    orientation_accuracy: 0.1 deg
    rate: 100 Hz
  landmarks:
    - {type: reflector, id: R1, x: -1.5 m, y: 4.5 m, theta: 0 deg}
    - {type: reflector, id: R2, x: 7.5 m, y: 4.5 m, theta: 180 deg}
    - {type: reflector, id: R3, x: 7.5 m, y: -4.5 m, theta: 180 deg}
    - {type: reflector, id: R4, x: -1.5 m, y: -4.5 m, theta: 0 deg}
  surface:
    material: sealed concrete
    friction_coefficient: 0.75
    method: ISO 7176-13
