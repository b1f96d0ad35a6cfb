"""A ClutterNav episode on the real (or emulated) cell, and what is learnt from its log.

    world.py        the two hardware worlds (`twin.rl.world.World`): `emulated_world.py` (the twin served
                    as hardware), `camera_world.py` (a calibrated camera, no truth), `cell_world.py` (shared)
    identity.py     which detection now is which object before (Hungarian matching)
    bin_check.py    a released object seen arriving in the bin (camera frames only)
    cell_env.py     the removal env on a cell: `twin.rl.episode.run_episode` runs hardware episodes
    shadow.py       the twin's prediction of each motion and the tracking error against the arm
    episode_log.py  Rerun logging: the measured robot under ``real/``, the twin under ``twin/``
    dataset_capture.py  a cell episode's dataset frames from the robot side (``run --dataset``)
    identify.py     servo identification (latency, bandwidth) from the arm's own log
"""
