"""The physics policy (layer 6): the MuJoCo humanoid under PD control, the state, action and
reward, the gymnasium environment, PPO and its workers, the inference runner the physics
node uses, and test-time fine-tuning. What the node runs (policy.py, config.py, sim.py,
observation.py, action.py) imports no training code."""
