"""The study's objects, and the lowest layer's support code.

Importing any of the project's packages imports this one first, which holds the libraries that
choose their code per CPU to one path (objects.support.numerics): numpy reads its setting when
it is first imported, so this runs before anything imports numpy.
"""

from objects.support.numerics import pin_environment

pin_environment()
