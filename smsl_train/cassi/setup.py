"""Runner wiring of the Cassi presets: the env, the rsl-rl config and the clips (unlabelled)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from smsl_train.cassi.env import CassiEnv
from smsl_train.env.config import EnvConfig
from smsl_train.env.resets import ExpertMotion

ALGORITHM = "smsl_train.cassi.algorithm:CassiPPO"
DEFAULT_MOTIONS = Path("motions") / "cassi"  # the six gaits (make motions)


def make_env(env_cfg: EnvConfig, cfg, motions: Sequence[ExpertMotion] | None) -> CassiEnv:
    """The training env of a Cassi TrainConfig ``cfg``."""
    return CassiEnv(env_cfg, cfg.cassi, expert=motions)


def rsl_rl_config(cfg) -> dict:
    """The SMSL runner's train_cfg with CassiPPO and its settings."""
    from smsl_train.trainer.config import to_dict
    from smsl_train.trainer.runner import rsl_rl_config as smsl_config

    out = smsl_config(cfg)
    out["algorithm"]["class_name"] = ALGORITHM
    out["algorithm"]["cassi"] = to_dict(cfg.cassi)
    return out


def clip_labels(paths: Sequence[str | Path]) -> list[str]:
    """The clips' skill labels (their ``skill`` field, else the file stem): for measuring the
    command-skill correspondence after training, never given to Cassi."""
    from dataset_tools import load_clip

    return [load_clip(p).skill or Path(p).stem for p in paths]
