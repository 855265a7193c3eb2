# Paper fig. 7b: relaxation at phi = 0 with a fixed amount of air, Vc = 1000, p0 = 1.2 (k = 0.5).
name: fig07_relax_fixed_vc1000
analysis: transient
material: {k: 0.5, jlim: 270}
air: {control: fixed, p0: 1.2, chamber_volume: 1000}
voltage: {program: constant, phi: 0}
time: {t_end: 10, outputs: 101}
# Richardson from 40 and 80 cells: the slow relaxation carries the largest space error of the paper's runs in
# time (fig. 7b's snap time 2.8e-4 off on 80 cells alone, 1.7e-5 extrapolated); fields from the 80-cell run
numerics: {cells: 40, extrapolation: richardson}
