"""Geometry shared by every layer of the twin, pure numpy, no MuJoCo.

    transforms.py  rotations (quaternion w-x-y-z, rotation vectors), 4x4 transforms ``T_a_b``
    obb.py         oriented boxes and the batched separating-axis test
    box.py         `Box`: one object's name, centre, size and orientation (world frame, metres)
"""
