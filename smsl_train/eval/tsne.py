"""t-SNE of joint trajectories coloured by skill, with the transitions (paper Figure 8b).

Points: the joint positions (8, rad) of each step of the recorded survival agents (every ordered
skill pair), labelled by the commanded skill, or by the transition ``first -> second`` during
the first ``transition_steps`` after a switch to another skill; and the expert clips' frames,
labelled ``expert <skill>``. Embedded together by scikit-learn's Barnes-Hut t-SNE (PCA
initialisation, a fixed seed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smsl_train.env import SKILLS
from smsl_train.eval.rollout import Rollout
from smsl_train.eval.tracking import ReferenceClip


@dataclass
class TsnePoints:
    x: np.ndarray  # (P, J) rad
    label: list[str]  # (P,)
    agent: np.ndarray  # (P,) int: recorded agent index, -1 for expert frames
    step: np.ndarray  # (P,) int: policy step (or clip frame)


def transition_label(first: int, second: int) -> str:
    return f"{SKILLS[first]} -> {SKILLS[second]}"


def collect_points(ro: Rollout, pairs: Sequence[tuple[int, int]], agents_per_pair: int, switch_step: int,
                   transition_steps: int, references: Sequence[ReferenceClip], max_points: int) -> TsnePoints:
    """The labelled points of the recorded agents of a survival rollout (recorded pair by pair,
    ``agents_per_pair`` each) and of the clips, evenly strided to at most ``max_points``."""
    if ro.joint_pos is None:
        raise ValueError("the rollout recorded no joint trajectories")
    xs, labels, agents, steps = [], [], [], []
    for r, agent in enumerate(ro.recorded):
        first, second = pairs[r // agents_per_pair]
        alive = ro.alive[agent]
        for t in np.nonzero(alive)[0]:
            if first != second and switch_step <= t < switch_step + transition_steps:
                lab = transition_label(first, second)
            else:
                lab = SKILLS[int(ro.skill[agent, t])]
            xs.append(ro.joint_pos[r, t])
            labels.append(lab)
            agents.append(r)
            steps.append(int(t))
    for ref in references:
        for t, q in enumerate(ref.q):
            xs.append(q)
            labels.append(f"expert {SKILLS[ref.skill]}")
            agents.append(-1)
            steps.append(t)
    x = np.asarray(xs, dtype=np.float64).reshape(-1, ro.joint_pos.shape[-1])
    # evenly strided: the transitions (the figure's point) get up to half the points, the rest the remainder
    trans = np.nonzero([" -> " in lab for lab in labels])[0]
    rest = np.nonzero([" -> " not in lab for lab in labels])[0]
    trans = trans[:: max(1, int(np.ceil(len(trans) / (max_points / 2))))]
    rest = rest[:: max(1, int(np.ceil(len(rest) / max(1, max_points - len(trans)))))]
    keep = np.sort(np.concatenate((trans, rest)))
    return TsnePoints(x[keep], [labels[i] for i in keep], np.asarray(agents)[keep], np.asarray(steps)[keep])


def embed(x: np.ndarray, perplexity: float, seed: int) -> tuple[np.ndarray, float]:
    """2-D t-SNE of (P, J) points; returns the embedding (P, 2) and the final KL divergence."""
    from sklearn.manifold import TSNE

    if len(x) < 5:
        raise ValueError(f"t-SNE needs at least 5 points, has {len(x)}")
    perplexity = min(perplexity, (len(x) - 1) / 3)
    tsne = TSNE(n_components=2, perplexity=perplexity, init="pca", random_state=seed, max_iter=1000)
    y = tsne.fit_transform(x)
    return y, float(tsne.kl_divergence_)
