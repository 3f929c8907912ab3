# The segway drawn in the rerun recordings (pipeline/robot_description.py): the URDF the PyBullet
# plant loads, written from the 13 parameters, posed by the state (body at (X, Y, r), heading
# theta, pitch psi; the wheels rolling without slip).
urdf: pipeline.plants.pybullet_segway.segway_urdf
pose: pipeline.plants.pybullet_segway.segway_pose
