"""MuJoCo sugar-beet field simulator: procedural field, Husky-like robot, D435i-like camera, sim node."""
