"""User-facing errors: one line that says what was wrong and what to do."""


class OgrgError(Exception):
    """An error the CLI prints as a single line, without a traceback.

    Raise it with a message that names the problem and the fix, e.g.
    ``OgrgError("no calibration file for rig 'lab-panda': run `ogrg calibrate --rig lab.toml`")``.
    """


class UnreachableGrasp(OgrgError):
    """No joint configuration reaches the grasp (or a segment of the pick) within limits."""


class DriverError(OgrgError):
    """A device stopped answering or reported a fault (dropped connection, reflex, timeout)."""


class ReflexError(DriverError):
    """The arm stopped itself on a reflex (a collision threshold, a joint limit) or a user stop: it moves again
    after error recovery (``ogrg arm recover``) once the cause is cleared."""
