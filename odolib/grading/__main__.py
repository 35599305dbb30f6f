"""``python -m odolib.grading``: the shortcut policy of every exercise, as the instructor guide's table."""

from .policy import policy_table

print(policy_table())
