"""The one exception type the command line turns into a one-line message."""


class InputError(ValueError):
    """Bad input from a user: a file, a column, a field or a flag.

    The message is one line that names where the problem is, the value found and what was
    expected; the command line prints it and exits with status 2, without a traceback.
    """
