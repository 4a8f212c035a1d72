"""What the learners share: the training env and its collection, worker processes, torch
checkpoint files, the run folders' CSV logs and the machine's hardware."""
