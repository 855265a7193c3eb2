# Paper figs. 15-17: voltage ramp phi = K t, K = 0.5, k = 0.5, fixed air Vc = 275, p0 = 1.9;
# up to phi = 0.2 (t_end = 0.2 / K), past the snap-through.
name: fig15_ramp_K05_vc275
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 275}
voltage: {program: ramp, rate: 0.5, phi_end: 0.2}
time: {t_end: 0.4, outputs: 101}
numerics: {cells: 80}
