# Paper fig. 8: viscoelastic (k = 0.5) p-V curve, long-time limit, phi = 0.11; gas lines Vc 525 (here)
# and 275 (drawn by dedae.studies.figures) through p0 = 1.9.
name: fig08_pv_long_phi011
analysis: curve
material: {k: 0.5, jlim: 270}
air: {control: fixed, p0: 1.9, chamber_volume: 525}
voltage: {program: constant, phi: 0.11}
curve: {limit: long, p_max: 2.5, V_max: 150, points: 400}
numerics: {cells: 80}
