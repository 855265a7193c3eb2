# Paper fig. 7a: relaxation at phi = 0 under a held pressure p = p0 = 0.8 (k = 0.5), below the
# long-time peak (~0.95): continuous creep, no snap.
name: fig07_relax_pressure_p080
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: pressure, p0: 0.8, pressure: 0.8}
voltage: {program: constant, phi: 0}
time: {t_end: 10, outputs: 101}
numerics: {cells: 80}
