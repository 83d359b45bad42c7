"""The post-dive hand-over's scalars <-> std_msgs/Float64MultiArray (``prior_handover``).

One row of float64 values, `HANDOVER_FIELDS` in order, named by ``layout.dim[0].label``
(the comma-separated field names, size = stride = number of fields: the convention of the
``*/table`` topics): ``time_s`` (the profile's time, s: pairs it with ``prior_profile``),
``ttw_scale_re``/``ttw_scale_im`` (the complex TTW scale a), ``ttw_scale_std``,
``surface_layer_east_m_s``/``surface_layer_north_m_s`` (w, m/s ENU),
``surface_layer_std_m_s``, ``short_dive`` (0/1). NaN = None (a short dive's scale, a
model without w). Other labels are ignored (a ``level_variance_m2_s2`` of earlier
versions: the window makes its own forecast now). Plausibility is not judged here
(`input_checks.check_handover_scalars`); docs/topics.md, "prior_handover".
"""

from __future__ import annotations

import math

import numpy as np

from glider_adcp_nav.estimators.prior import HandoverScalars

from .convert import adapts, expect_type, float_array
from .errors import MessageAdapterError

HANDOVER_FIELDS = ("time_s", "ttw_scale_re", "ttw_scale_im", "ttw_scale_std",
                   "surface_layer_east_m_s", "surface_layer_north_m_s",
                   "surface_layer_std_m_s", "short_dive")
HANDOVER_TYPE = "std_msgs/msg/Float64MultiArray"


def _pair(value: complex | None) -> tuple[float, float]:
    return (math.nan, math.nan) if value is None else (value.real, value.imag)


def handover_to_msg(kit, scalars: HandoverScalars):
    """Float64MultiArray of a hand-over's scalars (`prior.HandoverScalars`)."""
    if not isinstance(scalars, HandoverScalars):
        raise MessageAdapterError(f"expected HandoverScalars, got {type(scalars).__name__}",
                                  msgtype=HANDOVER_TYPE)
    values = (scalars.time_s, *_pair(scalars.ttw_scale), scalars.ttw_scale_std,
              *_pair(scalars.surface_layer), scalars.surface_layer_std_m_s,
              float(bool(scalars.short_dive)))
    n = len(HANDOVER_FIELDS)
    layout = kit.make("std_msgs/msg/MultiArrayLayout", dim=[
        kit.make("std_msgs/msg/MultiArrayDimension", label=",".join(HANDOVER_FIELDS),
                 size=n, stride=n)], data_offset=0)
    return kit.make(HANDOVER_TYPE, layout=layout, data=np.asarray(values, np.float64))


def _complex(cols: dict, re: str, im: str) -> complex | None:
    """Both parts NaN: None; one NaN: a malformed message."""
    a, b = cols[re], cols[im]
    if math.isnan(a) and math.isnan(b):
        return None
    if math.isnan(a) or math.isnan(b):
        raise MessageAdapterError(f"{re}/{im}: one part is NaN", reason="invalid_value",
                                  msgtype=HANDOVER_TYPE)
    return complex(a, b)


@adapts(HANDOVER_TYPE)
def handover_from_msg(msg) -> HandoverScalars:
    """`prior.HandoverScalars` of a ``prior_handover`` message (fields found by label,
    in any order); MessageAdapterError on a malformed one."""
    expect_type(msg, HANDOVER_TYPE)
    dims = list(msg.layout.dim)
    if len(dims) != 1:
        raise MessageAdapterError(f"layout has {len(dims)} dimensions, expected 1",
                                  reason="wrong_fields", msgtype=HANDOVER_TYPE)
    labels = tuple(str(dims[0].label).split(","))
    twice = sorted({f for f in labels if labels.count(f) > 1})
    if twice:
        raise MessageAdapterError(f"field label(s) {twice} given twice", reason="wrong_fields",
                                  msgtype=HANDOVER_TYPE)
    missing = [f for f in HANDOVER_FIELDS if f not in labels]
    if missing:
        raise MessageAdapterError(f"field label(s) {missing} missing from {labels}",
                                  reason="wrong_fields", msgtype=HANDOVER_TYPE)
    offset, n = int(msg.layout.data_offset), len(labels)
    data = np.asarray(msg.data, dtype=np.float64)
    if int(dims[0].size) != n or offset < 0 or data.size != offset + n:
        raise MessageAdapterError(f"{data.size} values, size {dims[0].size}, offset {offset} "
                                  f"for {n} labels", reason="length_mismatch",
                                  msgtype=HANDOVER_TYPE)
    row = float_array(HANDOVER_TYPE, "data", data[offset:], n)
    cols = {name: float(row[labels.index(name)]) for name in HANDOVER_FIELDS}
    if not math.isfinite(cols["time_s"]):
        raise MessageAdapterError("time_s is not finite", reason="bad_stamp",
                                  msgtype=HANDOVER_TYPE)
    if cols["short_dive"] not in (0.0, 1.0):
        raise MessageAdapterError(f"short_dive {cols['short_dive']} is not 0 or 1",
                                  reason="invalid_value", msgtype=HANDOVER_TYPE)
    return HandoverScalars(
        cols["time_s"], _complex(cols, "ttw_scale_re", "ttw_scale_im"), cols["ttw_scale_std"],
        _complex(cols, "surface_layer_east_m_s", "surface_layer_north_m_s"),
        cols["surface_layer_std_m_s"], cols["short_dive"] == 1.0)
