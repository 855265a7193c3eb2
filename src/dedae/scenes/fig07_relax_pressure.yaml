# Paper fig. 7a: relaxation at phi = 0 under a held pressure p = p0 = 1.2 (k = 0.5).
name: fig07_relax_pressure
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: pressure, p0: 1.2, pressure: 1.2}
voltage: {program: constant, phi: 0}
time: {t_end: 10, outputs: 101}
numerics: {cells: 80}
