"""Multi-view RGB-D capture with a UR5 and a wrist camera.

Modules: ``kinematics`` (UR5 DH forward kinematics, ur-analytic-ik inverse), ``cell`` (tote, hand-eye, home),
``plan`` (the 31-view cap, reachability, clearance, ordering), ``draw`` (a picture of a plan), ``hardware`` (the
``Arm`` and ``Camera`` protocols), ``sim`` (the simulated arm and camera). A pipeline: it imports ``synth`` and
``labeling``, never the server.
"""
