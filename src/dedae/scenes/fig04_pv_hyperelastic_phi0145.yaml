# Paper fig. 4: hyperelastic (k = 1) p-V equilibrium curve at phi = 0.145; gas line through p0 = 1.9 (Vc 525;
# the Vc 275 line is drawn by dedae.studies.figures from the same V0).
name: fig04_pv_hyperelastic_phi0145
analysis: curve
material: {k: 1, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 525}
voltage: {program: constant, phi: 0.145}
curve: {limit: short, p_max: 2.5, V_max: 150, points: 400}
numerics: {cells: 80}
