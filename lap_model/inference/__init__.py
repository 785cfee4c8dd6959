"""Inference, split by concern; :mod:`lap_model.reconstruct` is the public facade.

- :mod:`.stages`: the public stages ``prepare -> predict -> fit -> texture -> convert``
- :mod:`.loading`: weights -> a ready model (:class:`~.loading.LoadedModel`)
- :mod:`.preparation`: photos -> crops, landmarks, the landmark prior and tensors
- :mod:`.refinement`: per-subject fine-tuning with training's objective (:mod:`lap_model.objective`)
- :mod:`.collection_fit`: the test-time fit of the face to every photo
- :mod:`.conversion`: the model's output -> :class:`~lap_model.results.Reconstruction`
- :mod:`.face_region`: where the face lies in the canonical frame
- :mod:`.progress`: progress reports and cancellation
"""
