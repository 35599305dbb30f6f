"""The hidden cases of the course's exercises: instructor side, never in the installed package.

One module per course module (``m00.py`` ... ``m05.py``), each with ``HIDDEN``: exercise id ->
``{group: generator}`` (see :mod:`odolib.grading.hidden`). The grader loads this folder
(``c.TrustedChecks.hidden_cases`` in ``course/nbgrader_config.py``) and generates every hidden
case in its own process, seeded by the course secret and the student id; the released
exercises and the installed ``odolib`` contain none of it. The folder is public in the open
course repository, like ``solutions/``: what keeps a class's graded cases unknown is the course
secret (``course/.course-secret``), which is not. To add cases of your own, edit these modules
(or point ``c.TrustedChecks.hidden_cases`` at a private copy).
"""
