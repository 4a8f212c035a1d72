"""Errors a caller can handle: the one line they carry is what the user sees."""


class ModelError(Exception):
    """A model file is missing, corrupt, or does not match the learner that loads it."""
