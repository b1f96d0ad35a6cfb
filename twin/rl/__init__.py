"""The decision problem: what the policy sees, what it is offered, and the loop that runs it.

    observe.py   per-slot boxes from ground truth or from the depth camera (perception mode)
    support.py   what holds what up in a pile, from boxes alone
    features.py  the critic's state: per-object features (``paper`` and ``extended`` sets)
    offer.py     which objects an episode offers the policy, and when it is stuck
    episode.py   the episode runner: observe -> features -> policy -> removal -> outcome
    env.py       ``ClutterNav/Removal-v0``: the paper's MDP as a gymnasium env
"""
