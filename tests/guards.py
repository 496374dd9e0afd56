"""Hang guards of the subprocess tests.

A guard only stops a test that hangs; it never measures speed. It is long enough for a loaded
2-core machine to compile a specialisation of the loop that the session's warm-up
(``conftest.compiled_loop``) did not build.
"""

#: Seconds before a subprocess that has not finished is taken as hung.
HANG_S = 900
