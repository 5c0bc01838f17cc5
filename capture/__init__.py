"""Multi-view RGB-D capture with a UR5 and a wrist camera.

Modules: ``kinematics`` (UR5 DH forward kinematics, ur-analytic-ik inverse, UR pose vectors), ``cell`` (tote,
hand-eye, home), ``plan`` (the 31-view cap, reachability, clearance, ordering), ``draw`` (a picture of a plan),
``hardware`` (the ``Arm`` and ``Camera`` protocols and their errors), ``sim`` (the simulated arm and camera),
``session`` (a session's views, handed to a sink), ``charuco`` and ``calibration`` (hand-eye calibration; its
simulation in ``calibration_sim``), ``ur_rtde`` and ``realsense`` (the real arm and camera, picked by name in
``backends``), ``upload`` (the sink that sends views to a remote server's REST API). A pipeline: it imports
``synth`` and ``labeling``, never the server.
"""
