"""The package's exception hierarchy.

Every error raised on purpose by glider_adcp_nav derives from `GliderAdcpNavError`, so
a node callback or the CLI can catch exactly the package's own errors and let anything
else (a bug) surface. Messages name the field, value or path at fault; causes are chained.
"""

from __future__ import annotations


class GliderAdcpNavError(Exception):
    """Base class of every error raised on purpose by glider_adcp_nav."""


class ValidationError(GliderAdcpNavError, ValueError):
    """A data value is malformed: wrong shape, non-finite, out of range, out of order.

    `field` names the offending field (e.g. ``"AdcpEnsemble.cell_depth_m"``).
    """

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


class ConfigError(GliderAdcpNavError, ValueError):
    """A configuration value is invalid. Values are never silently corrected."""

    def __init__(self, field: str, message: str):
        super().__init__(f"configuration {field}: {message}")
        self.field = field
        self.reason = message

    @property
    def setting(self) -> str:
        """The setting's name without its class (``InverseConfig.depth_bin_m`` ->
        ``depth_bin_m``): what a user's file or flag calls it."""
        return self.field.split(".", 1)[-1]


class DataFileError(GliderAdcpNavError):
    """A data file (netCDF, bag, YAML) cannot be read or lacks what is needed.

    `path` is the file at fault.
    """

    def __init__(self, path, message: str):
        super().__init__(f"{path}: {message}")
        self.path = str(path)


class EstimationError(GliderAdcpNavError):
    """An estimator cannot produce an estimate from the data it was given."""
