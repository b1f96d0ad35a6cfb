"""The extended grasp search: the candidates tried when the default search finds no pinch.

`extended_search` derives it from the default `twin.skill.grasp.GraspParams`; the ranking,
finger volumes, guarded descent and slip watch are the same, only the space searched grows:

* **Longer levers**: slices up to ``LEVER`` (10 cm, default 6 cm) from the centre of mass
  along the pinch's y axis. Gravity then has a longer arm about the closing axis, so such a
  pinch closes with the lever force (`twin.skill.pick.grip_force`: full force, about twice the
  friction torque) and, should the object still turn in the fingers, the slip watch
  (`twin.skill.slip`) sets it down.
* **Steeper approaches**: up to ``TILT`` (60° from vertical, default 45°; a box leaning that
  far is approached along its own axes), mesh pinches also turned by ±40° about the closing
  axis. The UR5e reaches fewer of these poses; an unreachable one is skipped like any other.
* **Longer shoves**: a finger may push an unloaded neighbour's steep side by ``SHOVE``
  (25 mm, default 12 mm) instead of landing on it. What counts as a side that yields (leaning
  beyond the friction angle, carrying nothing) is unchanged.

Why a second tier and not new defaults: each relaxation costs something (a grasp farther from
the centre of mass holds less torque, a longer shove moves more of the pile), so it is paid only
where the default search leaves the object, or the whole pile, without a grasp. The limits were
chosen on validation seeds (YCB piles, 6000–6007 and 6000–6029) that no reported table uses:
validation episodes reached the target 13 of 16 times against 9 of 16 without the search
(`results/validation/README.md`, run ycb_v2). The lever went from 8 to 10 cm with the lever
force: the top object of a 12-object YCB pile on validation seeds 6000–6059 came out 48 of 60
times against 45 (hammers 18 of 22 against 15; 12 cm gave the same 48;
`results/ycb_top_object/validation_6000-6029.json`, key ``lever_6000-6059``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from twin.skill.grasp import GraspParams

LEVER = 0.10  # m, arm of gravity about the closing axis
TILT = float(np.radians(60.0))  # rad, approach from vertical
MESH_TILTS = tuple(float(np.radians(a)) for a in (20.0, -20.0, 40.0, -40.0))  # rad, about the closing axis
SHOVE = 0.025  # m a finger may push a yielding neighbour


def extended_search(p: GraspParams) -> GraspParams:
    """``p`` with the extended search's limits (module docstring); a limit ``p`` already sets
    wider is kept.

    :param p: the default search's parameters (a user's own settings carry over).
    :returns: the parameters of the extended search.
    """
    return replace(p, max_lever=max(p.max_lever, LEVER), max_tilt=max(p.max_tilt, TILT),
                   mesh_tilts=tuple(dict.fromkeys((*p.mesh_tilts, *MESH_TILTS))),
                   max_push=max(p.max_push, SHOVE), mesh_push=max(p.mesh_push, SHOVE))
