"""Inference, split by concern; :mod:`lap_model.reconstruct` is the public facade.

- :mod:`.loading`: weights -> a ready model (:class:`~.loading.LoadedModel`)
- :mod:`.preparation`: photos -> crops, landmarks, the landmark prior and tensors
- :mod:`.refinement`: per-subject fine-tuning with training's objective
- :mod:`.conversion`: the model's output -> :class:`~lap_model.results.Reconstruction`
- :mod:`.progress`: progress reports and cancellation
"""
