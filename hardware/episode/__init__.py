"""A ClutterNav episode on the real (or emulated) cell, and what is learnt from its log.

    world.py        what the run process knows about the cell: a camera (and, emulated only, truth)
    identity.py     which detection now is which object before (Hungarian matching)
    hw_episode.py   observe -> policy -> `twin.skill.skill.remove_object` on the real arm and gripper
    shadow.py       the twin's prediction of each motion and the tracking error against the arm
    episode_log.py  Rerun logging: the measured robot under ``real/``, the twin under ``twin/``
    identify.py     servo identification (latency, bandwidth) from the arm's own log
"""
