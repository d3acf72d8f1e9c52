# An L-shaped plate (a re-entrant corner) with a loop path following the L.
name: l-shape
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [500, 0], [500, 250], [250, 250], [250, 500], [0, 500]]
transducer: {mode: SH1, frequency_khz: 227, cycles: 7, magnet_rows: 6, aperture_mm: 20, receiver_offset_mm: 40, directions_deg: [0, 45, 90]}
robot:
  path_mm: [[100, 100], [400, 100], [400, 160], [160, 160], [160, 400], [100, 400], [100, 100]]
  step_mm: 5
simulation: {model: fdtd}
mapping: {resolution_mm: 2}
