"""Simulated PAD rig: RGB-D camera, turntable, scenes, human demonstrator (development aid)."""
