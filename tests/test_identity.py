"""Object identity across observations (`hardware.episode.identity`) and the real-cell disturbance path
(`hardware.episode.world.CameraWorld`: its positions and its confirmation of a removal) with the twin as the
camera: depth frames of the twin's overhead camera go through `twin.perception` exactly as a
RealSense frame would; the twin's truth is used only to check the answer."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from hardware.episode.identity import Tracks, assign, disturbance, pile_region, removal_confirmed, update
from hardware.episode.world import CameraWorld
from twin.perception.camera import CameraModel, render
from twin.sim.compose import ObjectSpec
from twin.sim.physics import TABLE_TOP_Z
from twin.sim.scene import Scene

GATE, THRESHOLD = 0.05, 0.01  # m: assignment gate, "moved" threshold (the defaults)


def _spec(i: int, size: tuple[float, float, float], x: float, y: float, yaw: float) -> ObjectSpec:
    return ObjectSpec(f"box_{i:02d}", size, (x, y, TABLE_TOP_Z + size[2] / 2),
                      (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))))


PILE = [_spec(0, (0.08, 0.08, 0.08), 0.38, -0.08, 0.1), _spec(1, (0.07, 0.09, 0.075), 0.50, -0.08, -0.3),
        _spec(2, (0.09, 0.075, 0.085), 0.62, -0.08, 0.2), _spec(3, (0.085, 0.08, 0.07), 0.38, 0.08, 0.6),
        _spec(4, (0.08, 0.085, 0.09), 0.50, 0.08, 0.0), _spec(5, (0.075, 0.08, 0.08), 0.62, 0.08, -0.5)]


def test_assignment_survives_an_index_shift_and_gates_far_pairs() -> None:
    p0 = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    s0 = np.full((3, 3), 0.08)
    assert assign(p0, s0, p0[1:], s0[1:]) == [(1, 0), (2, 1)]  # the first one left: no shift
    assert assign(2 * p0, s0, 2 * p0 + [0.06, 0, 0], s0) == []  # beyond the gate: no pair at all
    assert assign(p0[:1], s0[:1], p0[:1], np.array([[0.08, 0.2, 0.08]])) == []  # size gated too


def test_update_flags_expected_and_unexpected_vanishing_and_appearances() -> None:
    pos = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    size = np.full((3, 3), 0.08)
    first = update(Tracks.empty(), pos, size)
    assert first.ids.tolist() == [0, 1, 2] and first.appeared == [0, 1, 2]
    now = np.array([[0.2, 0.01, 0], [0.5, 0, 0]])  # 0 removed (expected), 1 gone, 2 nudged, a new one
    upd = update(first.tracks, now, size[:2], expected_gone={0})
    assert upd.ids.tolist() == [2, 3]
    assert upd.vanished == [0, 1] and upd.unexpected == [1] and upd.appeared == [3]
    again = update(first.tracks, now, size[:2], expected_gone={0})
    assert again.ids.tolist() == upd.ids.tolist()  # same input, same identities
    total, moved, gone = disturbance({"a": pos[1], "b": pos[2]}, {"b": now[0]}, THRESHOLD, GATE)
    assert moved == ["a"] and gone == ["a"] and total == pytest.approx(GATE + 0.01)
    region = pile_region(pos)
    assert removal_confirmed(0, upd, now, region) is True
    back = update(first.tracks, np.array([[0.03, 0.0, 0.0]]), size[:1], expected_gone={0})
    assert removal_confirmed(0, back, np.array([[0.03, 0.0, 0.0]]), region) is False  # still on the pile


@pytest.fixture
def cell() -> tuple[Scene, CameraWorld]:
    scene = Scene.build(PILE, with_robot=False)
    cam = CameraModel.from_mujoco(scene.model, scene.data, "overhead")
    renderer = mujoco.Renderer(scene.model, cam.height, cam.width)

    def camera() -> tuple[np.ndarray, CameraModel]:
        return render(renderer, scene.data, cam).depth, cam

    yield scene, CameraWorld(depth=camera, calibration=cam.T_base_cam, match_gate=GATE, settle_wait_s=0.0)
    renderer.close()


def _truth_name(scene: Scene, p: np.ndarray) -> str:
    names = scene.present
    return names[int(np.argmin(np.linalg.norm(scene.positions(names) - p, axis=1)))]


def _nudge(scene: Scene, name: str, dx: float) -> None:
    scene.data.qpos[scene._qadr[name]] += dx  # the object's free-joint x: a hand pushes it
    mujoco.mj_forward(scene.model, scene.data)


def test_real_cell_path_reports_only_the_nudged_object_moved(cell: tuple[Scene, CameraWorld]) -> None:
    scene, world = cell
    obs = world.observe()
    dets = [(n, b) for n, b in zip(obs.names, obs.boxes, strict=True) if b is not None]
    assert len(dets) == len(PILE)
    pick = str(dets[0][0])  # the first detection: removing it shifts every later index by one
    truth_of = {str(n): _truth_name(scene, b.pos) for n, b in dets}
    before = {n: p for n, p in world.positions().items() if n != pick}
    index_before = [b.pos for _, b in dets]
    scene.delete(truth_of[pick])
    pushed = next(n for n in before if truth_of[n] != truth_of[pick])
    _nudge(scene, truth_of[pushed], 0.03)
    after = world.positions(gone=pick)
    total, moved, gone = disturbance(before, after, THRESHOLD, GATE)
    assert moved == [pushed] and gone == []
    assert total == pytest.approx(0.03, abs=0.01)
    upd = world.last_update
    assert upd is not None and upd.appeared == [] and upd.unexpected == [] and upd.vanished == [int(pick[4:])]
    for n, p in after.items():  # every identity is still the same physical object
        assert _truth_name(scene, p) == truth_of[n]
    assert world.gone_from_pile(pick, before, dets[0][1].pos, after)
    # named by detection order (the old det_k: same k before and after) untouched ones "moved":
    obs2 = world.observe()
    index_after = [b.pos for b in obs2.boxes if b is not None]
    shifted = [np.linalg.norm(a - b) for a, b in zip(index_before[1:], index_after[1:], strict=False)]
    assert sum(d > THRESHOLD for d in shifted) > 1


def test_a_pick_that_fell_back_on_the_pile_is_dropped(cell: tuple[Scene, CameraWorld]) -> None:
    scene, world = cell
    obs = world.observe()
    pick, box = next((str(n), b) for n, b in zip(obs.names, obs.boxes, strict=True) if b is not None)
    before = {n: p for n, p in world.positions().items() if n != pick}
    _nudge(scene, _truth_name(scene, box.pos), -0.02)  # it slipped out and lies by the pile
    after = world.positions(gone=pick)
    assert not world.gone_from_pile(pick, before, box.pos, after)
    verdict = world.confirm_removal(pick, box, True, before, after)  # what a removal's record then says
    assert not verdict.success and verdict.reason == "dropped"


def _put(scene: Scene, name: str, xyz: tuple[float, float, float]) -> None:
    adr = scene._qadr[name]
    scene.data.qpos[adr:adr + 3] = xyz
    mujoco.mj_forward(scene.model, scene.data)


def test_a_released_object_must_be_seen_arriving_in_the_bin(cell: tuple[Scene, CameraWorld]) -> None:
    """The bin check on the real-cell path (`hardware.episode.bin_check`), camera frames only: an
    object put into the bin is seen arriving, also on top of another one; one that left the pile
    but went elsewhere is not; with the bin out of view there is nothing to check."""
    from hardware.episode.bin_check import BinRegion

    scene, world = cell
    region = BinRegion.from_model(scene.model)
    world.bin = region
    world.observe()
    assert world.last_frame is not None and region.in_view(world.last_frame.camera)
    cx, cy = region.centre_xy
    steps = [("box_04", (cx, cy, region.floor_z + 0.046), True),  # into the bin
             ("box_05", (cx + 0.01, cy, region.floor_z + 0.13), True),  # onto it: the heights rose
             ("box_01", (3.0, 3.0, TABLE_TOP_Z + 0.04), False)]  # off the pile, not into the bin
    for name, xyz, arrived in steps:
        before = world.last_frame
        _put(scene, name, xyz)
        world.observe()
        assert world.seen_in_bin(before) is arrived, name
    narrow = CameraModel(64, 48, 60.0, 60.0, 31.5, 23.5, world.last_frame.camera.T_base_cam)  # sees the pile only
    assert not region.in_view(narrow)
    world.last_frame = world.last_frame._replace(camera=narrow)
    assert world.seen_in_bin(world.last_frame) is True
