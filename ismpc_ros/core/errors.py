"""One exception root for the package, with subclasses that carry their evidence."""

from __future__ import annotations


class IsmpcError(Exception):
    """Root of every error raised on purpose by ismpc_ros."""


class ConfigError(IsmpcError, ValueError):
    """A parameter is missing, of the wrong type or out of range.

    Attributes:
        key: the parameter name, as written in the params file.
        value: the offending value (None when missing).
        reason: what is wrong with it.

    """

    def __init__(self, key: str, value: object, reason: str) -> None:
        self.key = key
        self.value = value
        self.reason = reason
        super().__init__(f"parameter '{key}' = {value!r}: {reason}")


class PlanError(IsmpcError, ValueError):
    """A footstep plan is malformed (NaN, non-increasing timestamps, bad side...).

    Attributes:
        index: index of the offending footstep in the plan as given (None if global).
        reason: what is wrong with it.

    """

    def __init__(self, reason: str, index: int | None = None) -> None:
        self.index = index
        self.reason = reason
        where = f"footstep {index}: " if index is not None else ""
        super().__init__(f"invalid footstep plan: {where}{reason}")


class SolverError(IsmpcError):
    """A QP backend is unknown or not installed."""


class KinematicsError(IsmpcError, ValueError):
    """A robot model cannot be loaded or a kinematic input is malformed (NaN, wrong shape...).

    Attributes:
        reason: what is wrong.
        name: the offending input, file or joint (None if global).

    """

    def __init__(self, reason: str, name: str | None = None) -> None:
        self.reason = reason
        self.name = name
        where = f"{name}: " if name is not None else ""
        super().__init__(f"kinematics: {where}{reason}")


class FieldError(IsmpcError, ValueError):
    """A value is unusable: the root of the errors that name a field, its value and why.

    Attributes:
        field: the offending input or output, e.g. 'com_position_in_world'.
        value: its value (None when there is none to show).
        reason: what is wrong with it.

    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        # not super(): in a subclass that is also a PlanError, PlanError's __init__ would come
        # next and rewrite the text as an 'invalid footstep plan'
        IsmpcError.__init__(self, self.describe())

    def describe(self) -> str:
        """The error's text."""
        return f"{self.field} = {self.value!r}: {self.reason}"


class StateError(FieldError):
    """A measured or estimated state is unusable (non-finite, absurdly far or fast)."""

    def describe(self) -> str:
        """The error's text: ``state 'field' = value: reason``."""
        return f"state '{self.field}' = {self.value!r}: {self.reason}"
