"""The course secret: what makes each class's hidden cases its own.

Hidden cases are generated from a seed derived from this secret and the student id
(:class:`odolib.grading.hidden.Context`), so they are reproducible on a regrade, differ between
students, and cannot be produced by anyone without the secret -- although the generators
themselves are public (``course/hidden/``). The secret is a file of the instructor's
(``course/.course-secret`` by default, git-ignored), created with 32 random bytes on the first
autograde and readable by its owner only. Keep it (and a copy of it): a regrade with another
secret grades other hidden cases.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

__all__ = ["SECRET_FILE", "course_secret"]

#: The default file name, in the course folder.
SECRET_FILE = ".course-secret"


def course_secret(path: str | Path, create: bool = True) -> bytes:
    """The secret stored at ``path``; with ``create``, a new one is written there (mode 0600)
    if the file does not exist. Raises ValueError for a file others may read or write, or one
    that holds no secret."""
    path = Path(path)
    if not path.exists():
        if not create:
            raise ValueError(f"path: no course secret at {path}")
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
        except FileExistsError:  # another grading worker created it just now
            return course_secret(path, create=False)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(32) + "\n")
    info = path.lstat()
    if stat.S_ISLNK(info.st_mode) or not stat.S_ISREG(info.st_mode):
        raise ValueError(f"path: the course secret {path} must be a regular file")
    if info.st_mode & 0o077:
        raise ValueError(f"path: the course secret {path} may be read by others (mode "
                         f"{stat.S_IMODE(info.st_mode):o}); run `chmod 600 {path}`")
    text = path.read_text().strip()
    if len(text) < 32:
        raise ValueError(f"path: {path} holds no course secret (expected at least 32 characters)")
    return text.encode()
