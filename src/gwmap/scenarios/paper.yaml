# The reference work's simulated experiment (feasibility study, Figs. 4, 5, 10, 11):
# a 10 mm mild-steel plate with a square hole standing for a welded square hollow
# section, a robot looping round it, an SH1 scan every 5 mm in three EMAT directions.
name: paper
material: {density_kg_m3: 7900, longitudinal_velocity_m_s: 5900, shear_velocity_m_s: 3200}
plate:
  thickness_mm: 10
  outline_mm: [[0, 0], [500, 0], [500, 500], [0, 500]]
  holes_mm: [[[200, 200], [300, 200], [300, 300], [200, 300]]]
transducer:
  mode: SH1
  frequency_khz: 227
  cycles: 7
  magnet_rows: 6
  aperture_mm: 20
  receiver_offset_mm: 40
  directions_deg: [0, 45, 90]
robot:
  path_mm: [[130, 130], [370, 130], [370, 370], [130, 370], [130, 130]]
  step_mm: 5
  heading: along_path
simulation:
  model: fdtd
  duration_us: auto
  noise_snr_db: null
  seed: 0
mapping:
  resolution_mm: 2
