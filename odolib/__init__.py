"""odolib: the reference library of the odometry course.

Every lecture imports its algorithms from here, and the autograder (``odolib.grading``) compares
students' functions with these reference implementations.
"""

__version__ = "0.1.0"
