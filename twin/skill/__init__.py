"""The removal skill: plan a grasp on boxes, execute it on any `Arm` and `Gripper`, measure the
outcome. Planning modules are pure functions on boxes; execution goes through the interface.

    grasp.py         pinch candidates from a box
    mesh_grasp.py    pinch candidates planned on an object's surface points and normals (meshes)
    mesh_support.py  what rests on an object, from surface points (piles with meshes)
    grasp_rank.py    rank candidates by what the fingers would do to the pile
    pick.py          one candidate on the arm: approach, guarded descent, close, lift, check
    push.py          a push that opens room for a pinch
    tip.py           tip a leaning or edge-standing box onto a stable face
    rearrange.py     push or tip when no pinch is feasible
    slip.py          the first centimetres of a lift, watched for a slip
    skill.py         `remove_object`: the removal skill, written once for sim and real
    predict.py       predict before acting: try the best candidates on a shadow twin
    removal.py       one removal on a twin scene (physical or deleted) and its disturbance
    rig.py           `Rig`: a settled scenario with the sim arm and gripper wired to its scene
"""
