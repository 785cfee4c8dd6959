"""Training: the three stages of section 4.3, the curriculum, optimisers, checkpoints, logs and DDP.

One room a concern: :mod:`.loop` (stages, DDP, the batch sources), :mod:`.objective` (what a stage
optimises, also used by per-subject refinement), :mod:`.checkpoint` (safetensors checkpoints and the
exported weights), :mod:`.logging` (CSV, plots, sample grids, the progress bar).  No model math lives
here: the forward is :class:`lap_model.model.LAPModel`, the loss terms are :mod:`lap_model.losses`.
"""
