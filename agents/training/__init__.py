"""Training: SB3 agents from rl-zoo-style YAML configs (``train``), seed sweeps (``sweep``),
Optuna search (``tune``), the residual policy's set-up (``residual``), validation during training
(``validation``), learning curves (``curves``) and the native vector env under SB3 (``vec_env``).
See ``docs/agents.md``."""
