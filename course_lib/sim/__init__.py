"""MuJoCo rendering and the animations of robot runs."""
