# sim-5x3dmd: five modular units like the 3dMD hand system (the paper's second
# data source). Each unit holds a stereo pair of monochrome cameras (for the
# projected speckle) and one colour camera for texture, 120 mm stereo baseline.
# Units sit 450 mm from the hand centre: four around the hand axis (y) at
# +-35 and +-145 degrees azimuth, tilted ~19 degrees toward the fingertips (+y),
# and one looking down from above (+z). 5 MP sensors 2448x2048, nominal fx = fy = 3600 px.
id: sim-5x3dmd
calibration_id: sim-5x3dmd-nominal
description: simulated 5-unit modular stereo system (3dMD-like)
defaults:
  backend: sim
  width: 2448
  height: 2048
  pixel_format: Mono8
  exposure_us: 4000
  gain_db: 0
  # The units are synchronised by one hardware trigger line (docs/CAPTURE.md).
  trigger: hardware
  intrinsics: {model: OPENCV, fx: 3600.0, fy: 3600.0, cx: 1223.5, cy: 1023.5, dist: [-0.02, 0.01, 0.0, 0.0, 0.0]}
  look_at_mm: [0, 0, 0]
cameras:
  - {id: u0_left, unit: unit0, address: u0_left, serial: SIM-u0_left, center_mm: [274.7, 102.4, 346.6], up: [0.0, 0.0, 1.0]}
  - {id: u0_right, unit: unit0, address: u0_right, serial: SIM-u0_right, center_mm: [210.7, 203.9, 346.6], up: [0.0, 0.0, 1.0]}
  - {id: u0_colour, unit: unit0, address: u0_colour, serial: SIM-u0_colour, center_mm: [197.1, 124.3, 391.3], up: [0.0, 0.0, 1.0], pixel_format: BGR8}
  - {id: u1_left, unit: unit1, address: u1_left, serial: SIM-u1_left, center_mm: [274.7, 102.4, -346.6], up: [0.0, 0.0, 1.0]}
  - {id: u1_right, unit: unit1, address: u1_right, serial: SIM-u1_right, center_mm: [210.7, 203.9, -346.6], up: [0.0, 0.0, 1.0]}
  - {id: u1_colour, unit: unit1, address: u1_colour, serial: SIM-u1_colour, center_mm: [288.3, 181.9, -302.0], up: [0.0, 0.0, 1.0], pixel_format: BGR8}
  - {id: u2_left, unit: unit2, address: u2_left, serial: SIM-u2_left, center_mm: [-210.7, 203.9, -346.6], up: [0.0, 0.0, 1.0]}
  - {id: u2_right, unit: unit2, address: u2_right, serial: SIM-u2_right, center_mm: [-274.7, 102.4, -346.6], up: [0.0, 0.0, 1.0]}
  - {id: u2_colour, unit: unit2, address: u2_colour, serial: SIM-u2_colour, center_mm: [-288.3, 181.9, -302.0], up: [0.0, 0.0, 1.0], pixel_format: BGR8}
  - {id: u3_left, unit: unit3, address: u3_left, serial: SIM-u3_left, center_mm: [-210.7, 203.9, 346.6], up: [0.0, 0.0, 1.0]}
  - {id: u3_right, unit: unit3, address: u3_right, serial: SIM-u3_right, center_mm: [-274.7, 102.4, 346.6], up: [0.0, 0.0, 1.0]}
  - {id: u3_colour, unit: unit3, address: u3_colour, serial: SIM-u3_colour, center_mm: [-197.1, 124.3, 391.3], up: [0.0, 0.0, 1.0], pixel_format: BGR8}
  - {id: u4_left, unit: unit4, address: u4_left, serial: SIM-u4_left, center_mm: [-60.0, 0.0, 450.0], up: [0.0, 1.0, 0.0]}
  - {id: u4_right, unit: unit4, address: u4_right, serial: SIM-u4_right, center_mm: [60.0, 0.0, 450.0], up: [0.0, 1.0, 0.0]}
  - {id: u4_colour, unit: unit4, address: u4_colour, serial: SIM-u4_colour, center_mm: [0.0, 70.0, 450.0], up: [0.0, 1.0, 0.0], pixel_format: BGR8}
