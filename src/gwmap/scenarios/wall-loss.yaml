# Wall loss (issue 12, the reference work's Fig. 2): a 10 mm mild-steel plate with a
# through-hole and four wall-loss regions of 3, 5 and 6 mm remaining (below SH1's
# cutoff thickness d_c = 7.05 mm at 227 kHz) and 8.5 mm remaining (shallow, above d_c:
# it must not be flagged). Every pose and direction fires SH1 at 227 kHz and SH0 at
# the same EMAT period (c_T / p = 161 kHz).
name: wall-loss
material: {density_kg_m3: 7900, longitudinal_velocity_m_s: 5900, shear_velocity_m_s: 3200}
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [700, 0], [700, 600], [0, 600]]
  holes_mm: [[[300, 270], [380, 270], [380, 330], [300, 330]]]
  wall_loss:
    - {polygon_mm: [[240, 490], [320, 490], [320, 560], [240, 560]], thickness_mm: 5}
    - {polygon_mm: [[400, 60], [480, 60], [480, 130], [400, 130]], thickness_mm: 3}
    - {polygon_mm: [[570, 260], [640, 260], [640, 340], [570, 340]], thickness_mm: 6}
    - {polygon_mm: [[60, 250], [130, 250], [130, 330], [60, 330]], thickness_mm: 8.5}
transducer:
  excitations: [{mode: SH1, frequency_khz: 227}, {mode: SH0, frequency_khz: auto}]
  cycles: 7
  magnet_rows: 6
  aperture_mm: 20
  receiver_offset_mm: 40
  directions_deg: [0, 45, 90]
robot:
  path_mm: [[210, 200], [490, 200], [490, 400], [210, 400], [210, 200]]
  step_mm: 10
  heading: along_path
simulation:
  model: fdtd
  duration_us: auto
  noise_snr_db: null
  seed: 0
mapping:
  resolution_mm: 2
