"""Every scene file compiles and steps 1 s with no MuJoCo warning; the composed twin too."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.sim.compose import compile_model, compose

ASSETS = Path(__file__).resolve().parents[1] / "assets"
SCENES = sorted(ASSETS.glob("*/scene.xml"))


def _warnings(d: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: int(d.warning[i].number)
            for i in range(mujoco.mjtWarning.mjNWARNING) if d.warning[i].number}


@pytest.mark.parametrize("path", SCENES, ids=[p.parent.name for p in SCENES])
def test_scene_file_steps_without_warnings(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, int(1.0 / m.opt.timestep))
    assert _warnings(d) == {}


def test_every_asset_folder_has_a_scene_and_a_readme():
    for folder in (p for p in ASSETS.iterdir() if p.is_dir()):
        assert (folder / "scene.xml").is_file(), folder
        assert (folder / "README.md").is_file(), folder


def test_composed_twin_steps_without_warnings():
    m = compile_model(compose([]))
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, 500)
    assert _warnings(d) == {}
    # Composition put the parts where their READMEs say: the overhead camera 1 m above the
    # base frame at x = 0.5 m, looking straight down; the gripper's TCP site 0.2185 m out along
    # the flange's z axis (assets/robotiq_3f/README.md), whatever pose the arm is in.
    mujoco.mj_forward(m, d)
    cam = m.camera("overhead").id
    np.testing.assert_allclose(d.cam_xpos[cam], [0.5, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(d.cam_xmat[cam].reshape(3, 3)[:, 2], [0.0, 0.0, 1.0], atol=1e-9)  # looks along -z
    tcp, flange = m.site("ur5e/robotiq_3f/tcp").id, m.site("ur5e/flange").id
    R_flange = d.site_xmat[flange].reshape(3, 3)
    np.testing.assert_allclose(R_flange.T @ (d.site_xpos[tcp] - d.site_xpos[flange]), [0.0, 0.0, 0.2185], atol=1e-6)
