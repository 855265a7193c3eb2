# The summary of the paper's figs. 12 and 15: the critical voltage of a ramp phi = K t for K in {0.5, 1} and
# chamber volumes Vc in {275, 525} (k = 0.5, p0 = 1.9, fixed air), beside the short-time (xi = 1, the
# hyperelastic quasi-static case of the figures) and long-time (xi = l) quasi-static critical voltages.
# Each ramp ends once its critical voltage is settled (events.critical: stop), at the latest at phi = 0.2.
name: study_fig12_fig15
base: fig12_ramp_K05_vc525.yaml
set: {events.critical: stop}
vary:
  voltage.rate: [0.5, 1]
  air.chamber_volume: [275, 525]
limits: true
