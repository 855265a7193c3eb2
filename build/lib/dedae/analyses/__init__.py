"""Stage 5, analyses: a scene run from start to Result.

The scene (scene), the recorder of stored states (recorder), the inflation, the critical voltage of ramps
(critical), and the drivers of the three analyses: transient (IDA segments with events and snap-throughs),
quasistatic (continuation in phi) and curve (p-V curves); run_scene dispatches; the observer carries progress,
checkpoints and stop requests in; results are frozen dataclasses (result).
May import: dedae.model, dedae.discrete, dedae.static, dedae.transient.
"""
