"""TD3 and TD3 with memory: td3.py (networks, replay buffer, update, files), lstm.py (the
memory's networks), training.py (the loop), recipes.py (named settings), tune.py (`walker-ros
tune`)."""
