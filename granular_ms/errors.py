"""The base exceptions of granular-ms.

Every domain error derives from :class:`GranularMSError`, so that the command line can tell a
problem the user can fix (a message naming the file, line or key) from a bug (a traceback):

- :class:`InputError` — bad input: a configuration value, an option, a data or result file
  that cannot be used. The command line exits with status 2.
- :class:`ComputationError` — valid input whose computation failed (Newton did not converge,
  a DEM run that is not quasi-static, a data set with no shear band). Exit status 1.

The message is one line and says where: ``"FILE line N: ..."``, ``"FILE: key 'x' ..."`` or
``"--option: ..."``. The existing package exceptions keep their names and derive from these
(``DicError``, ``ConfigError``, ``SnapshotError``, ... are ``InputError``; ``ConvergenceError``
is a ``ComputationError``), and keep deriving from ``ValueError`` / ``RuntimeError`` as before.
"""

from __future__ import annotations


class GranularMSError(Exception):
    """Base of every error granular-ms raises on purpose; ``exit_code`` is the CLI status."""

    exit_code = 1


class InputError(GranularMSError, ValueError):
    """Input that cannot be used; the message names the file, line, key or option."""

    exit_code = 2


class ComputationError(GranularMSError, RuntimeError):
    """A computation on valid input that failed; the message says what and where."""

    exit_code = 1
