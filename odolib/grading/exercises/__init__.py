"""The exercise registries, one module per course module (``m00`` ... ``m05``).

Each registers the graded functions of its module with :func:`odolib.grading.register`: the
reference implementation, the public ("basic") cases that the visible test cells run, the
comparison, the known mistakes and the shortcut policy. Hidden cases are not here: they live
with the instructor (``course/hidden/``, see :mod:`odolib.grading.hidden`).
"""
