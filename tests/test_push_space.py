"""`twin.skill.push_space`: pushes judged on mesh objects' surfaces, not their loose boxes.

An L-shaped object (two 20 mm bars along the -x and -y edges of a 200 × 200 × 40 mm box) stands
for a hammer: most of its box is air. A finger, a shoved box or a resting box in that air meets
nothing; on the bars they do.
"""

from __future__ import annotations

import numpy as np

from twin.geometry.box import Box
from twin.geometry.obb import OBB, box_obb, penetration, stack
from twin.skill.push_space import PushSpace

SPACING = 0.005


def _bar_surface(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples and outward normals on the faces of the axis-aligned bar [lo, hi]."""
    pts, nrm = [], []
    for k in range(3):
        i, j = (m for m in range(3) if m != k)
        u = np.arange(lo[i], hi[i] + 1e-9, SPACING)
        v = np.arange(lo[j], hi[j] + 1e-9, SPACING)
        uu, vv = (g.ravel() for g in np.meshgrid(u, v, indexing="ij"))
        for s, at in ((-1.0, lo[k]), (1.0, hi[k])):
            p = np.zeros((len(uu), 3))
            p[:, k], p[:, i], p[:, j] = at, uu, vv
            n = np.zeros_like(p)
            n[:, k] = s
            pts.append(p)
            nrm.append(n)
    return np.vstack(pts), np.vstack(nrm)


def l_shape(name: str, pos: tuple[float, float, float]) -> Box:
    a = _bar_surface(np.array([-0.1, -0.1, -0.02]), np.array([0.1, -0.08, 0.02]))
    b = _bar_surface(np.array([-0.1, -0.08, -0.02]), np.array([-0.08, 0.1, 0.02]))
    return Box(name, np.array(pos), np.array([0.2, 0.2, 0.04]), points=np.vstack([a[0], b[0]]),
               normals=np.vstack([a[1], b[1]]))


def cube(name: str, pos: tuple[float, float, float], side: float = 0.04) -> Box:
    return Box(name, np.array(pos), np.full(3, side))


def test_a_finger_in_the_air_of_a_mesh_box_meets_nothing_but_on_its_bar_it_does() -> None:
    ell = l_shape("ell", (0.5, 0.0, 0.02))
    space = PushSpace([ell])
    air = OBB(np.array([0.55, 0.05, 0.02]), np.eye(3), np.array([0.01, 0.01, 0.01]))
    bar = OBB(np.array([0.5, -0.09, 0.04]), np.eye(3), np.array([0.01, 0.01, 0.01]))  # across its top face
    assert penetration(stack([air]), stack([box_obb(ell)]))[0, 0] > 0  # the box test calls it blocked
    assert not space.meets([air])
    assert space.meets([bar])
    assert not space.meets([bar], skip="ell")


def test_a_box_shoved_into_a_mesh_lands_only_on_material() -> None:
    ell = l_shape("ell", (0.5, 0.0, 0.02))
    c = cube("c", (0.56, 0.06, 0.02))
    space = PushSpace([ell, c])
    into_air = Box("c", np.array([0.54, 0.04, 0.02]), np.full(3, 0.04))
    into_bar = Box("c", np.array([0.54, -0.07, 0.02]), np.full(3, 0.04))  # its -y face 10 mm into the bar
    assert space.landing(into_air, ["ell"])[0] == 0.0
    assert np.isclose(space.landing(into_bar, ["ell"])[0], 0.01, atol=SPACING)


def test_a_mesh_shoved_into_a_mesh_measures_the_overlap_along_the_normals() -> None:
    a = l_shape("a", (0.5, 0.0, 0.02))
    # b: one short bar on the -y edge of its box (x 0..0.1, y -0.1..-0.08 in its frame)
    pts, nrm = _bar_surface(np.array([0.0, -0.1, -0.02]), np.array([0.1, -0.08, 0.02]))

    def b_at(y: float) -> Box:
        return Box("b", np.array([0.5, y, 0.02]), np.array([0.2, 0.2, 0.04]), points=pts, normals=nrm)

    space = PushSpace([a, b_at(0.2)])
    into_air = b_at(0.1)  # its bar 10 cm into a's box, over a's open corner
    assert penetration(stack([box_obb(into_air)]), stack([box_obb(a)]))[0, 0] > 0.03  # the boxes overlap
    assert space.landing(into_air, ["a"])[0] == 0.0
    onto_bar = b_at(0.01)  # its bar (y -0.09..-0.07) 10 mm into a's bar (y -0.1..-0.08)
    assert np.isclose(space.landing(onto_bar, ["a"])[0], 0.01, atol=SPACING)


def test_a_box_over_a_mesh_box_air_is_not_carried_but_one_on_its_bar_is() -> None:
    ell = l_shape("ell", (0.5, 0.0, 0.02))
    over_air = cube("over_air", (0.55, 0.05, 0.061))
    on_bar = cube("on_bar", (0.5, -0.09, 0.061))
    assert not PushSpace([ell, over_air]).loaded("ell")
    assert PushSpace([ell, on_bar]).loaded("ell")
    assert PushSpace([ell, on_bar]).supports("on_bar") == {"ell"}


def test_cuboids_only_give_the_box_tests_answers() -> None:
    a, b = cube("a", (0.5, 0.0, 0.02)), cube("b", (0.545, 0.0, 0.02))
    top = cube("top", (0.52, 0.0, 0.061))
    space = PushSpace([a, b, top])
    moved = Box("a", np.array([0.51, 0.0, 0.02]), np.full(3, 0.04))
    want = penetration(stack([box_obb(moved)]), stack([box_obb(b)]))[0, 0]
    assert np.isclose(space.landing(moved, ["b"])[0], max(want, 0.0))
    assert space.loaded("a") and space.loaded("b") and not space.loaded("top")
    assert space.supports("top") == {"a", "b"}


def test_an_object_only_an_end_rests_on_may_be_lifted_one_carried_may_not():
    """`resting_on(bearing=True)`: a plank whose end lies on a box while its centre of mass lies
    over another support does not make the box covered; the same plank centred on it does."""
    from twin.skill.mesh_support import resting_on

    z0 = 0.0
    base = Box("base", np.array([0.0, 0.0, z0 + 0.025]), np.array([0.10, 0.10, 0.05]))
    other = Box("other", np.array([0.24, 0.0, z0 + 0.025]), np.array([0.10, 0.10, 0.05]))
    bridging = Box("plank", np.array([0.15, 0.0, z0 + 0.06]), np.array([0.26, 0.04, 0.02]))  # COM between them
    assert resting_on(base, [other, bridging]) == ["plank"]  # it touches the box from above
    assert resting_on(base, [other, bridging], bearing=True) == []  # but the other box carries its centre
    centred = Box("plank", np.array([0.02, 0.0, z0 + 0.06]), np.array([0.26, 0.04, 0.02]))
    assert resting_on(base, [other, centred], bearing=True) == ["plank"]


def test_a_pusher_may_carry_an_end_of_another_object_but_not_its_centre() -> None:
    """`PushSpace.bears` and `twin.skill.push.PushParams.carry_ends`: in a mesh pile a box that a
    plank only rests on with one end (its centre of mass over another box) may be pushed — the
    plank is held by that other box — while one the plank is centred on may not; with
    ``carry_ends`` off anything resting on it refuses it, and a pile of cuboids keeps the box test."""
    from collections import Counter

    from twin.skill.push import PushParams, plan_push

    far = l_shape("ell", (0.2, 0.35, 0.02))  # a mesh object out of reach: the pile is judged on surfaces
    base = Box("base", np.array([0.5, 0.0, 0.025]), np.array([0.10, 0.10, 0.05]))
    other = Box("other", np.array([0.74, 0.0, 0.025]), np.array([0.10, 0.10, 0.05]))
    end_on = Box("plank", np.array([0.65, 0.0, 0.06]), np.array([0.26, 0.04, 0.02]))  # COM between the boxes
    centred = Box("plank", np.array([0.52, 0.0, 0.06]), np.array([0.26, 0.04, 0.02]))
    ends = PushSpace([base, other, end_on, far])
    assert ends.loaded("base") and not ends.bears("base")
    assert PushSpace([base, other, centred, far]).bears("base")
    assert PushSpace([base, other, end_on]).bears("base") == PushSpace([base, other, end_on]).loaded("base")

    def refused_loaded(carry_ends: bool) -> int:
        why: Counter[str] = Counter()
        plan_push(base, [other, end_on, far], PushParams(carry_ends=carry_ends), refusals=why)
        return why["loaded"]

    assert refused_loaded(False) == refused_loaded(True) + 1  # the base itself, refused only without it

