"""Re-orienting what cannot be grasped: a box leaning 45° on a neighbour and a box standing on
its edge are tipped onto a stable face (a push above the centre of mass) and then removed; the
tip planner's geometry (landing pose, push direction away from the prop) on its own."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from twin.geometry.box import Box
from twin.geometry.transforms import matrix_to_quat, rotvec_to_matrix
from twin.sim import physics
from twin.sim.compose import ObjectSpec
from twin.sim.scenarios import Scenario
from twin.sim.scene import Scene
from twin.skill.push import plan_push
from twin.skill.rig import Rig
from twin.skill.tip import landing, plan_tip, tilt

S = 0.08  # m, cube side
T = physics.TABLE_TOP_Z


def leaning(theta_deg: float, twist_deg: float = 0.0, gap_y: float = 0.006) -> list[ObjectSpec]:
    """Cube ``b`` turned by ``theta`` about y (its top towards +x; ``twist`` turns that axis about
    z and the cube about its x), its lowest corner on the table and its +x-most corner against
    the cube ``n``; two walls along ±y, 6 mm from it, cover the side where its pinch across y
    would put finger B — not the place the tip lays it down."""
    tw = np.radians(twist_deg)
    R = rotvec_to_matrix([0, 0, tw]) @ rotvec_to_matrix([0, np.radians(theta_deg), 0]) @ rotvec_to_matrix([0, 0, -tw])
    R = R @ rotvec_to_matrix([tw, 0, 0])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * S / 2 @ R.T
    c = np.array([0.0, 0.0, T - corners[:, 2].min() + 0.0015])
    c[0] = (0.5 - S / 2 - 0.0005) - corners[:, 0].max()
    specs = [ObjectSpec("n", (S, S, S), (0.5, 0.0, T + S / 2 + 0.001)),
             ObjectSpec("b", (S, S, S), tuple(c), tuple(matrix_to_quat(R)))]  # type: ignore[arg-type]
    for sy in (-1, 1):
        specs.append(ObjectSpec(f"w{sy:+d}", (0.07, S, 0.09), (float(c[0]) + 0.03, sy * (S + gap_y), T + 0.046)))
    return specs


def _rig(specs: list[ObjectSpec]) -> Rig:
    scene = Scene.build(specs, sleep=True)
    settled, t = scene.settle()
    return Rig.from_scenario(Scenario("tip", 0, scene, "b", settled, t))


@pytest.mark.parametrize("case, theta, twist", [("leaning 45°", 45.0, 0.0), ("standing on an edge", 50.0, 20.0)])
def test_a_box_that_cannot_be_pinched_is_tipped_onto_a_face_and_removed(case, theta, twist):
    rig = _rig(leaning(theta, twist))
    boxes = {b.name: b for b in rig.scene.true_boxes()}
    b, others = boxes["b"], [o for n, o in boxes.items() if n != "b"]
    assert np.degrees(tilt(b)) > 40.0, f"{case}: the box settled at {np.degrees(tilt(b)):.1f}°"
    assert plan_tip(b, others) is not None
    before = {n: rig.scene.pos(n) for n in ("n", "w-1", "w+1")}
    out = rig.remove("b", "physical")
    skill = rig.last_skill
    assert skill is not None and skill.push is not None and skill.push["kind"] == "tip", skill and skill.push
    assert out.success, f"{case}: {out.outcome} ({out.message})"
    assert "b" in rig.scene.removed
    assert skill.push["ok"] and skill.push["shoved_m"] > 0.01  # the fingers pushed past the contact
    moved = max(float(np.linalg.norm(rig.scene.pos(n) - p)) for n, p in before.items())
    assert moved < 0.01, f"{case}: a neighbour moved {moved * 1000:.0f} mm"


def test_tip_planner_turns_the_box_away_from_its_prop_onto_a_face():
    rig = _rig(leaning(45.0))
    boxes = {b.name: b for b in rig.scene.true_boxes()}
    b, others = boxes["b"], [o for n, o in boxes.items() if n != "b"]
    assert plan_push(b, others) is None  # a leaning box is tipped, not shoved
    tip = plan_tip(b, others)
    assert tip is not None
    away = np.asarray(b.pos[:2]) - np.asarray(boxes["n"].pos[:2])
    assert float(tip.push.direction[:2] @ away) > 0, "the push must not go into the box it leans on"
    assert np.degrees(tip.turn) == pytest.approx(45.0, abs=3.0)
    assert np.degrees(tilt(tip.landed)) < 1.0 and tip.landed.pos[2] == pytest.approx(T + S / 2, abs=0.004)
    # pushed from above its centre of mass, at the fingertips, on a face that looks towards them
    assert tip.push.start[2, 3] > b.pos[2]
    # the landing pose of each face turns it onto that face
    for k in range(3):
        for s in (1.0, -1.0):
            land = landing(b, s * rotvec_to_matrix([0, np.radians(45), 0])[:, k], T)
            if land is not None:
                assert np.degrees(tilt(land[0])) < 1.0


def test_a_level_box_and_a_loaded_leaning_box_are_not_tipped():
    level = Box("b", np.array([0.5, 0.0, T + S / 2]), np.full(3, S))
    assert plan_tip(level, []) is None
    q = matrix_to_quat(rotvec_to_matrix([0, np.radians(45), 0]))
    lean = Box("b", np.array([0.5, 0.0, T + S * np.sqrt(2) / 2]), np.full(3, S), q)
    assert plan_tip(lean, []) is not None  # alone on the table: it can go either way
    on_it = Box("c", np.array([0.5, 0.0, T + S * np.sqrt(2) + 0.03]), np.array([0.06, 0.06, 0.06]))
    assert plan_tip(lean, [on_it]) is None  # something rests on it: turning it would throw that off


def test_push_refusals_say_why_no_push_was_planned():
    """`plan_push(refusals=...)` counts the reason of every refused pusher: a box something rests
    on is ``loaded``, a box leaning beyond 25° is ``leaning`` (a tip's case)."""
    b = Box("b", np.array([0.5, 0.0, T + S / 2]), np.full(3, S))
    on_it = Box("c", np.array([0.5, 0.0, T + 1.5 * S + 0.001]), np.full(3, S))
    refusals: Counter[str] = Counter()
    assert plan_push(b, [on_it], refusals=refusals) is None
    assert refusals["loaded"] == 1  # b carries c
    q = matrix_to_quat(rotvec_to_matrix([0, np.radians(45), 0]))
    lean = Box("l", np.array([0.5, 0.0, T + S * np.sqrt(2) / 2]), np.full(3, S), q)
    refusals.clear()
    assert plan_push(lean, [], refusals=refusals) is None
    assert refusals == Counter({"leaning": 1})
