"""The open3d pipeline: accuracy on the four scenarios (noise on and off), the target by colour,
the fast denoiser, and a perception-mode episode that never touches the ground truth."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from twin.errors import UsageError
from twin.perception import PerceptionParams, deproject, perceive
from twin.perception.camera import CameraModel, DepthNoise, render
from twin.perception.cloud import organised_cloud
from twin.perception.denoise import decimate, denoise_depth, guarded_mean
from twin.perception.evaluate import evaluate, visibility
from twin.perception.target import TargetColour, colour_mask, find_target
from twin.sim.scenarios import make_scenario

SEEDS = (0, 1, 2)
_FRAMES: dict[tuple[str, int], dict[str, object]] = {}


def frames(name: str, seed: int) -> dict[str, object]:
    """Depth (clean and noisy), RGB, visibility and truth of one settled scenario (cached)."""
    key = (name, seed)
    if key not in _FRAMES:
        sc = make_scenario(name, seed, with_robot=False)
        scene = sc.scene
        cam = CameraModel.from_mujoco(scene.model, scene.data, "overhead")
        r = mujoco.Renderer(scene.model, cam.height, cam.width)
        try:
            clean = render(r, scene.data, cam, rgb=True, segmentation=True)
            noisy = render(r, scene.data, cam, noise=DepthNoise(), rng=np.random.default_rng(seed))
        finally:
            r.close()
        assert clean.segmentation is not None
        truth = scene.true_boxes()
        vis = visibility(truth, clean.segmentation, clean.body_names, clean.depth, cam)
        _FRAMES[key] = dict(cam=cam, clean=clean.depth, noisy=noisy.depth, rgb=clean.rgb,
                            truth=truth, vis=vis, target=sc.target)
    return _FRAMES[key]


def score(name: str, noise: bool) -> dict[str, float]:
    """Pooled over seeds 0–2: recall, precision, median errors, target found / eligible / wrong."""
    matched = eligible = counted = dets = 0
    c_err: list[float] = []
    s_err: list[float] = []
    t_ok = t_elig = t_wrong = 0
    for seed in SEEDS:
        f = frames(name, seed)
        params = PerceptionParams.for_noisy_depth() if noise else PerceptionParams()
        res = perceive(f["noisy" if noise else "clean"], f["cam"], params)  # type: ignore[arg-type]
        ev = evaluate(res.boxes, f["truth"], f["vis"])  # type: ignore[arg-type]
        dets += ev.n_detections
        matched += len(ev.matches)
        eligible += ev.n_eligible
        vis = f["vis"]
        good = [m for m in ev.matches if vis[m[1]][1] >= 0.3]  # type: ignore[index]
        counted += len(good)
        c_err += [m[2] for m in good]
        s_err += [m[3] for m in good]
        k, _ = find_target(f["rgb"], res)  # type: ignore[arg-type]
        found = res.boxes[k].name if k is not None else None
        truth_of = {d: t for d, t, _, _ in ev.matches}
        if found is not None and truth_of.get(found) != f["target"]:
            t_wrong += 1
        if vis[f["target"]][1] >= 0.3:  # type: ignore[index]
            t_elig += 1
            t_ok += int(found is not None and truth_of.get(found) == f["target"])
    return dict(recall=counted / max(eligible, 1), precision=matched / max(dets, 1),
                centroid=float(np.median(c_err)), size=float(np.median(s_err)),
                target_ok=t_ok, target_eligible=t_elig, target_wrong=t_wrong)


def check(name: str, noise: bool) -> None:
    s = score(name, noise)
    assert s["recall"] >= 0.95 and s["precision"] >= 0.95, s
    assert s["centroid"] <= 0.005 and s["size"] <= 0.008, s
    assert s["target_wrong"] == 0, f"the colour picked another object: {s}"
    assert s["target_ok"] >= 0.95 * s["target_eligible"], s


@pytest.mark.parametrize("noise", [False, True], ids=["clean", "noisy"])
@pytest.mark.parametrize("name", ["clutter", "pyramid", "stack", "wall"])
def test_accuracy_and_target_by_colour(name, noise):
    """Seeds 0–2 pooled: recall/precision ≥ 0.95, median errors ≤ 5 / 8 mm; the target found
    by colour in ≥ 95 % of the frames with ≥ 30 % of its top visible, never another object."""
    check(name, noise)


def test_open3d_cloud_is_the_pinhole_deprojection():
    f = frames("clutter", 0)
    for stride in (1, 2):
        a = organised_cloud(f["clean"], f["cam"], stride)  # type: ignore[arg-type]
        b = deproject(f["clean"], f["cam"], stride)  # type: ignore[arg-type]
        assert a.shape == b.shape
        assert np.array_equal(np.isnan(a), np.isnan(b))
        assert np.nanmax(np.abs(a - b)) < 1e-9


def test_decimation_keeps_points_on_their_rays():
    """A tilted plane decimated 2× and seen by the decimated camera lands on the same plane."""
    cam = CameraModel(64, 48, 50.0, 50.0, 31.5, 23.5)
    uu, _ = np.meshgrid(np.arange(64.0), np.arange(48.0))
    depth = (1.0 / (1.0 + 0.2 * (uu - cam.cx) / cam.fx)).astype(np.float32)  # plane z + 0.2x = 1
    d2, c2 = denoise_depth(depth, cam, 2, passes=0)
    p = deproject(d2, c2).reshape(-1, 3)
    assert c2.width == 32 and c2.height == 24
    assert np.max(np.abs(p[:, 2] + 0.2 * p[:, 0] - 1.0)) < 2e-4


def test_guarded_mean_smooths_noise_but_keeps_a_step():
    rng = np.random.default_rng(0)
    depth = np.where(np.arange(80)[None, :] < 40, 1.0, 1.08) * np.ones((60, 80))
    noisy = (depth + rng.normal(0, 0.004, depth.shape)).astype(np.float32)
    out = guarded_mean(decimate(noisy, 1), jump_m=0.02, passes=2)
    assert np.std(out[:, 5:35] - 1.0) < 0.5 * np.std(noisy[:, 5:35] - 1.0)
    assert abs(np.median(out[:, 39]) - 1.0) < 0.004 and abs(np.median(out[:, 40]) - 1.08) < 0.004
    nan = noisy.copy()
    nan[:2] = np.nan
    assert np.isnan(decimate(nan, 2)[0]).all() and np.isfinite(decimate(nan, 2)[1:]).all()


def test_target_colour_parsing_and_mask():
    assert TargetColour.parse("black").rgb == (0, 0, 0)
    assert TargetColour.parse("10,200,30").rgb == (10, 200, 30)
    for bad in ("pink", "1,2", "1,2,300"):
        with pytest.raises(UsageError):
            TargetColour.parse(bad)
    img = np.zeros((2, 2, 3), np.uint8)
    img[0, 0] = (200, 200, 200)
    img[1, 1] = (40, 40, 60)
    assert colour_mask(img, TargetColour()).tolist() == [[False, True], [True, True]]


def test_no_target_when_nothing_has_its_colour():
    f = frames("clutter", 0)
    res = perceive(f["clean"], f["cam"], PerceptionParams())  # type: ignore[arg-type]
    k, _ = find_target(f["rgb"], res, TargetColour((0, 255, 0), tol=30))  # type: ignore[arg-type]
    assert k is None
    with pytest.raises(UsageError, match="align"):
        find_target(np.zeros((10, 10, 3), np.uint8), res)


def test_perception_episode_runs_without_ground_truth(monkeypatch):
    """Physical episode, source perception: the robot side never reads the truth (the truth
    accessors raise); the truth still scores the removals."""
    import twin.skill.skill
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import run_episode
    from twin.robot.sim_arm import SimArm
    from twin.sim.scene import Scene

    def no_truth(*_a: object, **_k: object) -> None:
        raise AssertionError("ground truth read on the robot side")

    real_pick = twin.skill.skill.try_pick

    def pick(arm, gripper, g, p, track, *rest):  # type: ignore[no-untyped-def]
        assert track is None, "the lift check used the true object height"
        assert arm.obstacle_boxes is not None, "the arm avoided the true poses"
        return real_pick(arm, gripper, g, p, track, *rest)

    import twin.robot.sim_arm

    real_line = twin.robot.sim_arm.plan_line

    def line(ik, q0, poses, *rest, **kw):  # type: ignore[no-untyped-def]
        assert poses is None, "a line was planned around the true poses"
        return real_line(ik, q0, poses, *rest, **kw)

    monkeypatch.setattr(SimArm, "_true_obstacle_poses", no_truth)
    monkeypatch.setattr(Scene, "true_boxes", no_truth)
    monkeypatch.setattr(twin.skill.skill, "try_pick", pick)
    monkeypatch.setattr(twin.robot.sim_arm, "plan_line", line)
    env = RemovalEnv(mode="physical", source="perception")

    def top(obs, feas, rng):  # type: ignore[no-untyped-def]
        ok = np.flatnonzero(feas)
        return int(max(ok, key=lambda i: obs.boxes[i].pos[2]))

    try:
        res = run_episode(env, top, "top", "pyramid", 0, max_steps=2)
    finally:
        env.close()
    assert res.end in ("target", "empty", "cap") and res.attempts >= 1, res
    assert res.removals >= 1


def test_perceive_cli_records_rgb_and_reports_the_target(tmp_path, capsys):
    import json

    from twin.cli import main
    from twin.viz import read_recording

    rrd = tmp_path / "p.rrd"
    assert main(["perceive", "--scenario", "clutter", "--seed", "0", "--noise", "--json",
                 "--rrd", str(rrd), "--rgb"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pipeline"] == "open3d" and out["target"]["correct"] is True
    assert out["metrics"]["recall"] >= 0.95
    assert "Image:buffer" in read_recording(rrd).components("/perception/camera/image/rgb")
    assert main(["perceive", "--scenario", "stack", "--rgb"]) == 2  # --rgb needs --rrd
    assert "--rrd" in capsys.readouterr().err


def test_a_detection_linked_to_no_true_object_is_still_attempted():
    """Perception, physical: the robot side takes the detection it chose whatever the truth link
    says; the twin scores what lands in the bin. The top graspable detection of a pyramid, its
    link erased (as for a ghost or two boxes seen as one), is grasped, and the true object under
    it is the one removed; the disturbance is measured on all the others."""
    from twin.rl.env import RemovalEnv
    from twin.rl.episode import feasible_slots
    from twin.skill.predict import PredictParams

    env = RemovalEnv(mode="physical", source="perception")
    try:
        env.reset(seed=0, options={"scenario": "pyramid", "scenario_seed": 1})
        assert env.last is not None and env.scenario is not None
        slots = [int(i) for i in np.flatnonzero(feasible_slots(env.last))]
        slot = max(slots, key=lambda i: env.last.boxes[i].pos[2])  # type: ignore[union-attr]
        box = env.last.boxes[slot]
        assert box is not None
        scene = env.scenario.scene
        under = min(scene.present, key=lambda n: float(np.linalg.norm(scene.pos(n) - box.pos)))
        env.last.names[slot] = None
        outcome = env.remove_slot(slot)
        with pytest.raises(UsageError, match="shadow"):
            RemovalEnv(mode="physical", source="perception", predict=PredictParams(candidates=2))
    finally:
        env.close()
    assert outcome.outcome != "unmatched"
    assert outcome.success, outcome
    assert outcome.object == under and under in scene.removed
    assert under not in outcome.moved_names
