# Paper fig. 4: hyperelastic (k = 1) p-V equilibrium curve at phi = 0.17; gas line through p0 = 1.9 (Vc 525;
# the Vc 275 line is drawn by dedae.studies.figures from the same V0).
name: fig04_pv_hyperelastic_phi017
analysis: curve
material: {k: 1, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 525}
voltage: {program: constant, phi: 0.17}
curve: {limit: short, p_max: 2.5, V_max: 150, points: 400}
# N = 100 on the curves' grid (numerics.grading null: g = 3): fig. 5's seven equilibria within 1.2e-3 in V,
# the fold pair near p = 1.4782 / 1.4789 resolved; the fold list (8 folds) is the same at 100, 200 and 400 cells.
numerics: {cells: 100}
