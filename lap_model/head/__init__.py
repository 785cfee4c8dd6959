"""The full head (issue 21, docs/head.md): ICT-FaceKit's template fitted to a reconstruction.

``build.build_head(reconstruction, scale)`` -> ``build.HeadArrays``; ``export.write_head`` writes its
files.  numpy and scipy only: no bpy, nothing of training or the synthetic-data generator.
"""
