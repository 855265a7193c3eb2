"""Stage 4, transient: the viscoelastic balloon as one index-1 DAE on SUNDIALS IDA.

The residual and analytic sparse Jacobian (dae), the event table (events) and one IDA segment with its event
function and output interpolation (segment).
May import: dedae.model, dedae.discrete, dedae.static.
"""
