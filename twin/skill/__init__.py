"""The removal skill: plan a grasp on boxes, execute it on any `Arm` and `Gripper`, measure the
outcome. Planning modules are pure functions on boxes; execution goes through the interface.

    grasp.py         pinch candidates from a box
    grasp_shapes.py  pinch candidates for objects of any shape (box + surface points)
    grasp_rank.py    rank candidates by what the fingers would do to the pile
    pick.py          one candidate on the arm: approach, guarded descent, close, lift, check
    push.py          a push that opens room for a pinch
    skill.py         `remove_object`: the removal skill, written once for sim and real
    predict.py       predict before acting: try the best candidates on a shadow twin
    removal.py       one removal on a twin scene (physical or deleted) and its disturbance
    rig.py           `Rig`: a settled scenario with the sim arm and gripper wired to its scene
"""
