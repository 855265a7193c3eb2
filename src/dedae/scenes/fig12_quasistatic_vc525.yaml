# Paper figs. 12-14: the hyperelastic (k = 1) quasi-static case, phi from 0 to 0.2, fixed air Vc = 525, p0 = 1.9.
name: fig12_quasistatic_vc525
analysis: quasistatic
material: {k: 1, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 525}
voltage: {program: ramp, rate: 1, phi_end: 0.2}
time: {t_end: 0.2, outputs: 101}
numerics: {cells: 80}
