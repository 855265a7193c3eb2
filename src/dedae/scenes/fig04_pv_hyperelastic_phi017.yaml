# Paper fig. 4: hyperelastic (k = 1) p-V equilibrium curve at phi = 0.17; gas line through p0 = 1.9 (Vc 525;
# the Vc 275 line is drawn by dedae.studies.figures from the same V0).
name: fig04_pv_hyperelastic_phi017
analysis: curve
material: {k: 1, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 525}
voltage: {program: constant, phi: 0.17}
curve: {limit: short, p_max: 2.5, V_max: 150, points: 400}
# g = 5, N = 200 (finer than the curves' default g = 3, N = 100 in every cell): all ten folds, with the narrow
# inner pair p = 1.478365 / 1.478347 at pole stretch 8.0-8.4 (shooting) that g = 3 resolves only from 450 cells
# (docs/numerics.md, the inner fold pair at phi = 0.17).
numerics: {cells: 200, grading: 5}
