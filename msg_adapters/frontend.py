"""Builds the public API of a front end (`ros` or `bag`) by binding one kit.

Both front ends therefore expose exactly the same names with the same signatures
(minus the kit), and there is one implementation of each conversion.
"""

from __future__ import annotations

import functools
import inspect

from . import convert, handover, navigation, profiles, visual

#: Conversions that build messages (take the kit first).
BUILDERS = {
    "ensemble_to_msg": convert.ensemble_to_msg,
    "attitude_to_msg": convert.attitude_to_msg,
    "depth_to_msg": convert.depth_to_msg,
    "ttw_to_msg": convert.ttw_to_msg,
    "gps_fix_to_msg": convert.gps_fix_to_msg,
    "stamp_from_time_s": convert.stamp_from_time_s,
    "stamp_from_time_ns": convert.stamp_from_time_ns,
    "profile_to_cloud": profiles.profile_to_cloud,
    "profiles_to_cloud": profiles.profiles_to_cloud,
    "profile_to_table": profiles.profile_to_table,
    "profiles_to_table": profiles.profiles_to_table,
    "handover_to_msg": handover.handover_to_msg,
    "state_to_odometry": navigation.state_to_odometry,
    "state_to_navsatfix": navigation.state_to_navsatfix,
    "datum_to_navsatfix": navigation.datum_to_navsatfix,
    "track_to_path": navigation.track_to_path,
    "profile_markers": visual.profile_markers,
    "diagnostics_to_msg": visual.diagnostics_to_msg,
}

#: Conversions that read messages (kit-free: both message kinds share attribute names).
READERS = {
    "ensemble_from_msg": convert.ensemble_from_msg,
    "attitude_from_msg": convert.attitude_from_msg,
    "depth_from_msg": convert.depth_from_msg,
    "depth_variance_from_msg": convert.depth_variance_from_msg,
    "attitude_covariance_from_msg": convert.attitude_covariance_from_msg,
    "ttw_from_msg": convert.ttw_from_msg,
    "gps_fix_from_msg": convert.gps_fix_from_msg,
    "time_s_from_stamp": convert.time_s_from_stamp,
    "time_ns_from_stamp": convert.time_ns_from_stamp,
    "profile_from_cloud": profiles.profile_from_cloud,
    "profiles_from_cloud": profiles.profiles_from_cloud,
    "profile_from_table": profiles.profile_from_table,
    "profiles_from_table": profiles.profiles_from_table,
    "handover_from_msg": handover.handover_from_msg,
    "state_from_odometry": navigation.state_from_odometry,
    "datum_from_navsatfix": navigation.datum_from_navsatfix,
    "diagnostics_from_msg": visual.diagnostics_from_msg,
}


def bind(kit, func):
    """`func(kit, *args)` as `f(*args)`, keeping name, docstring and signature."""
    @functools.wraps(func)
    def bound(*args, **kwargs):
        return func(kit, *args, **kwargs)

    sig = inspect.signature(func)
    bound.__signature__ = sig.replace(parameters=list(sig.parameters.values())[1:])
    return bound


def public_api(kit) -> dict:
    api = {name: bind(kit, func) for name, func in BUILDERS.items()}
    api.update(READERS)
    api["make_message"] = kit.make
    return api
