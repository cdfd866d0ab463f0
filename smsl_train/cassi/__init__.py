"""Cassi (Li et al., ICRA 2023), the SMSL paper's section 5.1 baseline, on the SMSL env and runner.

Presets ``cassi`` (full features), ``cassi-pos`` (joint positions and base orientation only) and
``cassi-sta`` (cassi-pos with the SMSL paper's STA): a discrete skill variable z (one-hot, K
gaits) held through each episode and seen by the policy, an imitation discriminator on
[phi(s), phi(s')] and an ensemble of skill classifiers on windows of phi (docs/cassi.md).

Modules: config (settings and their sources), presets (the three TrainConfigs), features (phi),
expert (phi of the clips by kinematic playback), skills (classifier ensemble, buffers, rewards),
env (CassiEnv: z in the observation), algorithm (CassiPPO), setup (runner wiring), evaluate and
experiment (``smsl-train experiment sta``).
"""
