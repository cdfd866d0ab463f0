"""Evaluation of trained policies and the paper's experiments (section 5).

Modules: config (EvalConfig, noise conditions), rollout (batched recorded rollouts, samplers),
survival (ordered skill pairs, Figure 5), tracking (per-command rollouts: trajectories and
velocity tracking), dtw (DTW and the command-to-skill correspondence, Figure 6, Tables 3-4),
tsne (Figure 8b), logs (TensorBoard curves, Figures 7 and 8a), figures, report (Markdown +
JSON), evaluate (the whole evaluation of a checkpoint), ablation (smsl-train experiment ablation).
"""

from smsl_train.eval.config import PAPER_NOISE, EvalConfig, NoiseCondition

__all__ = ["PAPER_NOISE", "EvalConfig", "NoiseCondition"]
