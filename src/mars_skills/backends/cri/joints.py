"""The one place where CRI joint coordinates meet ours (robots.md §3.1–3.4).

CRI sends and takes joint angles in degrees with joint zero = arm straight up (§3.3: the iRC
driver reads `ros = cri + offset` with the offset only for its tilted `00` URDF; AIRLab's
straight-up URDF uses offset 0). Our `REBEL` spec (robots/catalog.py) uses the AIRLab chain with
the same straight-up zero, in radians, with J2/J3/J5 positive about +y and the base x axis
forward — which the CRI data sample in §3.1 confirms (FK of CRI joints (0, −20, 110, 0, 90, 0)
gives the pose the controller reported, within 1.5 mm). So the mapping is a unit conversion:
every offset is 0° and every sign +1. They are kept as named constants so that a correction
(§3.6/§7.1: the signs of A1/A4/A6 are not yet confirmed by the sample, where they are all 0)
changes this file only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from mars_skills.backends.cri.errors import CRIArgumentError
from mars_skills.robots.spec import Joint6

CRI_ZERO_DEG: Joint6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
"""CRI reading (deg) at our joint zero, per joint. All 0: both zeros are "arm straight up"."""

CRI_SIGN: tuple[int, int, int, int, int, int] = (1, 1, 1, 1, 1, 1)
"""+1 where a positive CRI angle is a positive rotation of our joint about its DH z axis."""


def _six(values: Sequence[float], what: str) -> tuple[float, ...]:
    if len(values) != 6:
        raise CRIArgumentError(
            f"{what} needs the 6 robot axes, got {len(values)} values "
            "(for STATUS joint slots pass status.joints_setpoint_deg[:6])"
        )
    return tuple(float(v) for v in values)


def cri_deg_to_q_rad(cri_deg: Sequence[float]) -> Joint6:
    """Our joint angles (6,) in rad from CRI joint angles A1…A6 (6,) in degrees."""
    a = _six(cri_deg, "cri_deg_to_q_rad")
    q = [s * math.radians(d - z) for d, z, s in zip(a, CRI_ZERO_DEG, CRI_SIGN, strict=True)]
    return (q[0], q[1], q[2], q[3], q[4], q[5])


def q_rad_to_cri_deg(q_rad: Sequence[float]) -> Joint6:
    """CRI joint angles A1…A6 (6,) in degrees from our joint angles (6,) in rad."""
    q = _six(q_rad, "q_rad_to_cri_deg")
    a = [z + s * math.degrees(x) for x, z, s in zip(q, CRI_ZERO_DEG, CRI_SIGN, strict=True)]
    return (a[0], a[1], a[2], a[3], a[4], a[5])
