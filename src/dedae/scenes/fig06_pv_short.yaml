# Paper fig. 6: viscoelastic (k = 0.5) p-V curve, short-time limit (xi = 1), phi = 0;
# gas lines Vc 500 (here) and 5000 (drawn by dedae.studies.figures) through p0 = 1.2.
name: fig06_pv_short
analysis: curve
material: {k: 0.5, jlim: 270}
air: {control: fixed, p0: 1.2, chamber_volume: 500}
voltage: {program: constant, phi: 0}
curve: {limit: short, p_max: 2.5, V_max: 150, points: 400}
numerics: {cells: 80}
