"""The MuJoCo simulation: a concrete vibrator at a dam pour block, with exact ground truth.

``Episode`` runs the machine and yields labelled frames; ``simulate`` writes a data set.
Rendering is headless (``MUJOCO_GL=egl``, set on import of ``vibrack.sim.episode``).
"""
