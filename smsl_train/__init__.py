"""smsl trainer: AMP on joint-position transitions + STA + ACSM on rsl-rl PPO, in MuJoCo."""
