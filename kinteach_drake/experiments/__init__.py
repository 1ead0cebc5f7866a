"""The paper's experiments, one module each; every experiment writes
``DIR/summary.json`` and its figures, and is reachable as
``kinteach experiment NAME``."""
