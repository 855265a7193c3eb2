# The ramp-rate study: critical voltage against K, log-spaced over 0.01 - 10, for chamber volumes 275, 525 and
# 1000 (k = 0.5, p0 = 1.9, fixed air; 40 cells: the critical voltage to about 1e-3), with the short- and
# long-time quasi-static limits of each chamber. Each ramp ends once its critical voltage is settled.
name: study_ramp_wide
base: fig12_ramp_K05_vc525.yaml
set: {numerics.cells: 40, events.critical: stop}
vary:
  voltage.rate: {log: [0.01, 10, 10]}
  air.chamber_volume: [275, 525, 1000]
limits: true
