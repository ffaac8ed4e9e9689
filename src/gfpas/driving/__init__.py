"""The driving world: highway-env roads seen through an ego camera under visual conditions."""

import os

import gymnasium as gym

# highway-env renders through pygame: "dummy" silently draws all-black frames.
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")

if "gfpas/Drive-v0" not in gym.registry:
    gym.register(id="gfpas/Drive-v0", entry_point="gfpas.driving.env:DriveEnv")
