# MuJoCo InvertedPendulum-v5: a 1-D action in [-3, 3], +1 per step upright; a fast continuous-control check.
name: InvertedPendulum-v5
