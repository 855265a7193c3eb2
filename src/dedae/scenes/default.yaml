# The mission in one run (paper fig. 9): a balloon inflated to p0 = 1.9 over a small chamber (Vc = 275),
# a constant voltage phi = 0.12 switched on at t = 0+; the viscoelastic membrane creeps, bulges at the pole
# and snaps through; the hoop stress turns compressive.
name: default
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 275}
voltage: {program: constant, phi: 0.12}
time: {t_end: 10, outputs: 101}
numerics: {cells: 100}
