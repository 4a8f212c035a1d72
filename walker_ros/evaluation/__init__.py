"""Measuring policies: episodes in process or through the nodes (`evaluate`), the robustness
suite, and the seed paper's experiments (`reproduce`)."""
