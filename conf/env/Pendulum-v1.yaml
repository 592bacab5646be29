# Fast checks: 1-D action in [-2, 2], 200-step episodes.
name: Pendulum-v1
reward_scale: 1.0
