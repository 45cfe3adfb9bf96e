"""The physics: constants, atmosphere, vehicle, equations of motion, the problem, trajectories, plant.

The lowest layer: it imports nothing else of the package.
"""
