"""Reinforcement-learning agents (PPO, SAC via Stable-Baselines3) for ``DualUAVSecure-v0``.

The agents, ``train.py`` and the BCD-graded reports arrive with issue #4; this package is
reserved for them and holds no code yet.
"""
