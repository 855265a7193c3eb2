# Paper figs. 9-11: constant voltage phi = 0.12 switched on at t = 0+, fixed air Vc = 275, p0 = 1.9, k = 0.5.
name: fig09_constant_phi012_vc275
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 275}
voltage: {program: constant, phi: 0.12}
time: {t_end: 10, outputs: 101}
numerics: {cells: 80}
