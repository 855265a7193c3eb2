"""Stage 2, discrete: the membrane on a grid in the Lagrangian coordinate X.

The grid and the layout of the shape unknowns (grid), the discrete energy with its exact gradient and Hessian
and the enclosed volume (membrane), and sparse assembly with precomputed scatter maps (sparse).
May import: dedae.model.
"""
