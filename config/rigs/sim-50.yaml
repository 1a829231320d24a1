# sim-50: a 50-camera close-range photogrammetry rig like the paper's scanner
# (Yang et al. 2020: 50 camera modules around the hand). Generated layout:
# 50 directions of a Fibonacci sphere with the wrist/arm entry cone removed
# (35 degrees around -y, the arm comes in from -y, fingers point +y), on an
# ellipsoid 300 mm (x, z) by 345 mm (y) around the hand centre at the origin.
# Sensors: 8 MP (3280x2464, 1.12 um pixels) read 2x2 binned at 1640x1232;
# nominal 4.4 mm lens -> fx = fy = 1980 px at the binned resolution.
# Rig frame: millimetres. The calibration replaces the nominal models.
id: sim-50
calibration_id: sim-50-nominal
description: simulated 50-camera hand scanner (close range, 8 MP modules, binned)
defaults:
  backend: sim
  width: 1640
  height: 1232
  pixel_format: Mono8
  exposure_us: 8000
  gain_db: 0
  # One hardware trigger line fires all 50 cameras, as on a clinical rig (the sim
  # backend models the line: docs/CAPTURE.md). `trigger: software` makes each camera
  # thread send its own software trigger instead (the exposure skew is then the
  # threads' scheduling).
  trigger: hardware
  white_balance: [1.0, 1.0]
  intrinsics: {model: OPENCV, fx: 1980.0, fy: 1980.0, cx: 819.5, cy: 615.5, dist: [-0.05, 0.02, 0.0, 0.0, 0.0]}
  look_at_mm: [0, 0, 0]
cameras:
  - {id: cam00, address: cam00, serial: SIM-cam00, center_mm: [56.9, 338.7, 0.0], up: [0.0, 0.0, 1.0]}
  - {id: cam01, address: cam01, serial: SIM-cam01, center_mm: [-72.1, 326.2, 66.0], up: [0.0, 0.0, 1.0]}
  - {id: cam02, address: cam02, serial: SIM-cam02, center_mm: [10.9, 313.6, -124.5], up: [0.0, 0.0, 1.0]}
  - {id: cam03, address: cam03, serial: SIM-cam03, center_mm: [89.1, 301.1, 116.2], up: [0.0, 0.0, 1.0]}
  - {id: cam04, address: cam04, serial: SIM-cam04, center_mm: [-161.9, 288.5, -28.6], up: [0.0, 0.0, 1.0]}
  - {id: cam05, address: cam05, serial: SIM-cam05, center_mm: [151.9, 276.0, -96.6], up: [0.0, 0.0, 1.0]}
  - {id: cam06, address: cam06, serial: SIM-cam06, center_mm: [-50.3, 263.5, 187.1], up: [0.0, 0.0, 1.0]}
  - {id: cam07, address: cam07, serial: SIM-cam07, center_mm: [-94.9, 250.9, -182.7], up: [0.0, 0.0, 1.0]}
  - {id: cam08, address: cam08, serial: SIM-cam08, center_mm: [203.7, 238.4, 74.4], up: [0.0, 0.0, 1.0]}
  - {id: cam09, address: cam09, serial: SIM-cam09, center_mm: [-209.6, 225.8, 86.5], up: [0.0, 0.0, 1.0]}
  - {id: cam10, address: cam10, serial: SIM-cam10, center_mm: [99.9, 213.3, -213.6], up: [0.0, 0.0, 1.0]}
  - {id: cam11, address: cam11, serial: SIM-cam11, center_mm: [73.0, 200.7, 232.8], up: [0.0, 0.0, 1.0]}
  - {id: cam12, address: cam12, serial: SIM-cam12, center_mm: [-217.6, 188.2, -126.1], up: [0.0, 0.0, 1.0]}
  - {id: cam13, address: cam13, serial: SIM-cam13, center_mm: [252.2, 175.6, -55.4], up: [0.0, 0.0, 1.0]}
  - {id: cam14, address: cam14, serial: SIM-cam14, center_mm: [-152.0, 163.1, 216.3], up: [0.0, 0.0, 1.0]}
  - {id: cam15, address: cam15, serial: SIM-cam15, center_mm: [-34.7, 150.5, -267.7], up: [0.0, 0.0, 1.0]}
  - {id: cam16, address: cam16, serial: SIM-cam16, center_mm: [210.2, 138.0, 177.2], up: [0.0, 0.0, 1.0]}
  - {id: cam17, address: cam17, serial: SIM-cam17, center_mm: [-279.2, 125.5, 11.5], up: [0.0, 0.0, 1.0]}
  - {id: cam18, address: cam18, serial: SIM-cam18, center_mm: [200.9, 112.9, -200.0], up: [0.0, 0.0, 1.0]}
  - {id: cam19, address: cam19, serial: SIM-cam19, center_mm: [-13.3, 100.4, 286.7], up: [0.0, 1.0, 0.0]}
  - {id: cam20, address: cam20, serial: SIM-cam20, center_mm: [-185.9, 87.8, -222.7], up: [0.0, 0.0, 1.0]}
  - {id: cam21, address: cam21, serial: SIM-cam21, center_mm: [290.2, 75.3, 39.0], up: [0.0, 0.0, 1.0]}
  - {id: cam22, address: cam22, serial: SIM-cam22, center_mm: [-242.2, 62.7, 168.5], up: [0.0, 0.0, 1.0]}
  - {id: cam23, address: cam23, serial: SIM-cam23, center_mm: [65.1, 50.2, -289.6], up: [0.0, 1.0, 0.0]}
  - {id: cam24, address: cam24, serial: SIM-cam24, center_mm: [148.3, 37.6, 258.7], up: [0.0, 0.0, 1.0]}
  - {id: cam25, address: cam25, serial: SIM-cam25, center_mm: [-285.1, 25.1, -90.9], up: [0.0, 0.0, 1.0]}
  - {id: cam26, address: cam26, serial: SIM-cam26, center_mm: [272.2, 12.5, -125.7], up: [0.0, 0.0, 1.0]}
  - {id: cam27, address: cam27, serial: SIM-cam27, center_mm: [-115.8, 0.0, 276.7], up: [0.0, 1.0, 0.0]}
  - {id: cam28, address: cam28, serial: SIM-cam28, center_mm: [-101.5, -12.5, -282.1], up: [0.0, 1.0, 0.0]}
  - {id: cam29, address: cam29, serial: SIM-cam29, center_mm: [264.9, -25.1, 139.2], up: [0.0, 0.0, 1.0]}
  - {id: cam30, address: cam30, serial: SIM-cam30, center_mm: [-288.4, -37.6, 76.0], up: [0.0, 0.0, 1.0]}
  - {id: cam31, address: cam31, serial: SIM-cam31, center_mm: [160.5, -50.2, -249.7], up: [0.0, 0.0, 1.0]}
  - {id: cam32, address: cam32, serial: SIM-cam32, center_mm: [50.0, -62.7, 290.7], up: [0.0, 1.0, 0.0]}
  - {id: cam33, address: cam33, serial: SIM-cam33, center_mm: [-231.5, -75.3, -179.3], up: [0.0, 0.0, 1.0]}
  - {id: cam34, address: cam34, serial: SIM-cam34, center_mm: [289.1, -87.8, -24.0], up: [0.0, 0.0, 1.0]}
  - {id: cam35, address: cam35, serial: SIM-cam35, center_mm: [-194.9, -100.4, 210.7], up: [0.0, 0.0, 1.0]}
  - {id: cam36, address: cam36, serial: SIM-cam36, center_mm: [1.4, -112.9, -283.5], up: [0.0, 1.0, 0.0]}
  - {id: cam37, address: cam37, serial: SIM-cam37, center_mm: [187.8, -125.5, 207.0], up: [0.0, 0.0, 1.0]}
  - {id: cam38, address: cam38, serial: SIM-cam38, center_mm: [-273.8, -138.0, -25.4], up: [0.0, 0.0, 1.0]}
  - {id: cam39, address: cam39, serial: SIM-cam39, center_mm: [215.0, -150.5, -163.2], up: [0.0, 0.0, 1.0]}
  - {id: cam40, address: cam40, serial: SIM-cam40, center_mm: [-47.3, -163.1, 260.1], up: [0.0, 0.0, 1.0]}
  - {id: cam41, address: cam41, serial: SIM-cam41, center_mm: [-137.5, -175.6, -218.5], up: [0.0, 0.0, 1.0]}
  - {id: cam42, address: cam42, serial: SIM-cam42, center_mm: [242.5, -188.2, 66.5], up: [0.0, 0.0, 1.0]}
  - {id: cam43, address: cam43, serial: SIM-cam43, center_mm: [-217.1, -200.7, 111.4], up: [0.0, 0.0, 1.0]}
  - {id: cam44, address: cam44, serial: SIM-cam44, center_mm: [82.0, -213.3, -221.1], up: [0.0, 0.0, 1.0]}
  - {id: cam45, address: cam45, serial: SIM-cam45, center_mm: [85.5, -225.8, 210.1], up: [0.0, 0.0, 1.0]}
  - {id: cam46, address: cam46, serial: SIM-cam46, center_mm: [-196.0, -238.4, -92.9], up: [0.0, 0.0, 1.0]}
  - {id: cam47, address: cam47, serial: SIM-cam47, center_mm: [196.8, -250.9, -60.7], up: [0.0, 0.0, 1.0]}
  - {id: cam48, address: cam48, serial: SIM-cam48, center_mm: [-97.9, -263.5, 167.1], up: [0.0, 0.0, 1.0]}
  - {id: cam49, address: cam49, serial: SIM-cam49, center_mm: [-37.8, -276.0, -176.0], up: [0.0, 0.0, 1.0]}
