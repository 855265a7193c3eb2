# The ramp-rate study from a long-time stable start: as study_ramp_wide, but inflated to p0 = 0.9, below the
# long-time pressure peak k x 1.9087 = 0.954, so that creep alone cannot carry the balloon over the first
# pressure hump (at the paper's p0 = 1.9 it does under slow ramps, see README). K log-spaced over 0.001 - 10
# (13 values), Vc in {275, 525, 1000}; 40 cells; each ramp ends once its critical voltage is settled.
name: study_ramp_wide_p09
base: fig12_ramp_K05_vc525.yaml
set: {numerics.cells: 40, events.critical: stop, air.p0: 0.9, voltage.phi_end: 0.6}
vary:
  voltage.rate: {log: [0.001, 10, 13]}
  air.chamber_volume: [275, 525, 1000]
limits: true
