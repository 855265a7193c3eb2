# Paper figs. 12-14: voltage ramp phi = K t, K = 1.0, k = 0.5, fixed air Vc = 525, p0 = 1.9;
# up to phi = 0.2 (t_end = 0.2 / K), past the snap-through.
name: fig12_ramp_K1_vc525
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 525}
voltage: {program: ramp, rate: 1.0, phi_end: 0.2}
time: {t_end: 0.2, outputs: 101}
numerics: {cells: 80}
