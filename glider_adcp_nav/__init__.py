"""glider_adcp_nav: Doppler-aided navigation and ocean current profiles for gliders.

The core (this package minus `io`, `cli` and `nodes`) imports only numpy and scipy:
it is usable from a notebook and testable without ROS. Conventions (time, depth, ENU,
angles, ADCP velocity sign) are stated once, in `glider_adcp_nav.types`.
"""

from .dive import DiveRecord
from .errors import ConfigError, DataFileError, EstimationError, GliderAdcpNavError, ValidationError
from .types import (
                     AdcpEnsemble,
                     Attitude,
                     CurrentProfile,
                     DepthSample,
                     GliderState,
                     GpsFix,
                     TtwSample,
)

__version__ = "0.1.0"

__all__ = [
    "AdcpEnsemble", "Attitude", "ConfigError", "CurrentProfile", "DataFileError",
    "DepthSample", "DiveRecord", "EstimationError", "GliderAdcpNavError", "GliderState",
    "GpsFix", "TtwSample", "ValidationError", "__version__",
]
