# A quadrilateral plate with no edge parallel to the axes and a rotated square hole.
name: oblique
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [520, 80], [480, 520], [-40, 440]]
  holes_mm: [[[240, 190], [300, 240], [250, 300], [190, 250]]]
transducer: {mode: SH1, frequency_khz: 227, cycles: 7, magnet_rows: 6, aperture_mm: 20, receiver_offset_mm: 40, directions_deg: [0, 45, 90]}
robot:
  path_mm: [[110, 120], [390, 150], [370, 390], [90, 360], [110, 120]]
  step_mm: 5
simulation: {model: fdtd}
mapping: {resolution_mm: 2}
