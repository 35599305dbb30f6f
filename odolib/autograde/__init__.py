"""The autograding machinery the instructor runs (nothing here is needed by a student).

* :mod:`.sandbox`, :mod:`.kernel`: the grading kernel's sandbox (bubblewrap, a separate user, limits);
* :mod:`.execute`: nbgrader's Execute, hardened (sandboxed kernels, restarts, output cap, test
  cells verified by the grader -- :mod:`.trusted`);
* :mod:`.trusted`, :mod:`.secret`: the grader's side of the checks (hidden cases generated from the
  course secret and the student id, compared in the grader's own process);
* :mod:`.sanitize`: the submission shown to people as sanitised HTML (formgrader and feedback);
* :mod:`.testcells`, :mod:`.redact`, :mod:`.feedback`: nbgrader preprocessors for deleted test
  cells, hidden test lines and tracebacks in the feedback;
* :mod:`.shard`, :mod:`.integrity`, :mod:`.warm`: parallel grading, the integrity report, caches.
"""
