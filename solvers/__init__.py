"""Model-based solvers for the dual-UAV problem: the paper's BCD/SCA algorithm and its benchmarks.

The solver (issue #3) builds on :mod:`uav_secure_env.physics`, ``Scenario``, ``Plan`` and
``score_plan``; this package is reserved for it and holds no code yet.
"""
