# Paper fig. 7a: relaxation at phi = 0 under a held pressure p = p0 = 0.8 (k = 0.5), below the
# long-time peak (~0.95): continuous creep, no snap.
name: fig07_relax_pressure_p080
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: pressure, p0: 0.8, pressure: 0.8}
voltage: {program: constant, phi: 0}
time: {t_end: 10, outputs: 101}
# Richardson from 40 and 80 cells: the slow relaxation carries the largest space error of the paper's runs in
# time (fig. 7b's snap time 2.8e-4 off on 80 cells alone, 1.7e-5 extrapolated); fields from the 80-cell run
numerics: {cells: 40, extrapolation: richardson}
