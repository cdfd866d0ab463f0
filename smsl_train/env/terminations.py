"""Why an episode ends: falls (terminal) and time limits (time-outs, bootstrapped by PPO).

Terminal, per the commanded skill (config.TerminationConfig):
- ground contact of any watched link group (default: base, upper legs, shins incl. knees; see
  config for why the shins are watched: the kneeling exploit of DOMAIN.md section 3);
- orientation out of the skill's limits: |roll| > max_roll or nose-up pitch outside
  [min_pitch, max_pitch], with the angles defined in state.py;
- a simulation that MuJoCo reports as failed, or any non-finite state;
- optional (``biped_front_feet_end_after_standing``): a front foot on the ground under the biped
  command after the robot stood in this half (both front feet above ``stood_front_feet``);
- optional (``contact_grace_s``): in the first seconds of a half, only the grace links' contact
  (default the base) counts, so that a hard landing after a skill switch can be recovered. The
  contacts it forgives are reported (``graced_contact``) for the env's optional penalty.
Time-outs (not the agent's doing): the episode's step limit, and on the rough terrain, a base
that reaches the edge of the finite height-field patch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dataset_tools.files import InputError
from smsl_train.env.config import TerminationConfig
from smsl_train.env.state import RobotState

EDGE_MARGIN = 0.5  # m, distance from the terrain patch's edge at which an episode times out
TERMINAL_CAUSES = ("contact", "front_feet_down", "orientation", "invalid")  # Terminations' terminal fields


@dataclass
class Terminations:
    contact: torch.Tensor  # (N,) bool
    front_feet_down: torch.Tensor  # (N,) bool: biped that had stood puts a front foot down (optional rule)
    orientation: torch.Tensor  # (N,) bool
    invalid: torch.Tensor  # (N,) bool: simulation failed or non-finite state
    time_limit: torch.Tensor  # (N,) bool
    terrain_edge: torch.Tensor  # (N,) bool
    graced_contact: torch.Tensor  # (N,) bool: a watched link touches but the grace forgave it (not terminal)

    @property
    def terminated(self) -> torch.Tensor:
        return self.contact | self.front_feet_down | self.orientation | self.invalid

    def cause(self) -> torch.Tensor:
        """(N,) long: index into TERMINAL_CAUSES of the first terminal rule that holds, -1 none."""
        flags = torch.stack([getattr(self, c) for c in TERMINAL_CAUSES], dim=1)
        first = flags.int().argmax(dim=1)
        return torch.where(flags.any(dim=1), first, torch.full_like(first, -1))

    @property
    def time_out(self) -> torch.Tensor:
        """Time-outs that are not also terminal (a terminal state is never bootstrapped)."""
        return (self.time_limit | self.terrain_edge) & ~self.terminated

    @property
    def done(self) -> torch.Tensor:
        return self.terminated | self.time_limit | self.terrain_edge


class TerminationRule:
    def __init__(
        self,
        cfg: TerminationConfig,
        link_contact_groups: dict[str, list[int]],
        num_skills: int,
        device: torch.device,
        num_envs: int,
        biped: int,
        policy_dt: float,
    ):
        num_links = sum(len(v) for v in link_contact_groups.values())
        if len(cfg.terminating_links) != num_skills or len(cfg.orientation) != num_skills:
            raise InputError(f"termination config needs one entry per skill ({num_skills})")
        self.link_mask = torch.stack(
            [_group_mask(groups, link_contact_groups, num_links) for groups in cfg.terminating_links]
        ).to(device)  # (skills, k)
        if len(cfg.contact_grace_s) != num_skills:
            raise InputError(f"contact_grace_s needs one entry per skill ({num_skills})")
        self.grace_mask = _group_mask(cfg.contact_grace_links, link_contact_groups, num_links).to(device)  # (k,)
        self.grace_steps = torch.tensor([round(g / policy_dt) for g in cfg.contact_grace_s], device=device)
        self.half_steps = torch.zeros(num_envs, dtype=torch.long, device=device)  # steps into this half
        self.max_roll = torch.tensor([o.max_roll for o in cfg.orientation], device=device)
        self.min_pitch = torch.tensor([o.min_pitch for o in cfg.orientation], device=device)
        self.max_pitch = torch.tensor([o.max_pitch for o in cfg.orientation], device=device)
        self.cfg = cfg
        self.biped = biped
        self.stood = torch.zeros(num_envs, dtype=torch.bool, device=device)  # stood in this half

    def reset(self, ids: torch.Tensor) -> None:
        """Episode start or skill switch: the robot has not stood yet, and the grace restarts."""
        self.stood[ids] = False
        self.half_steps[ids] = 0

    def evaluate(
        self,
        state: RobotState,
        skill: torch.Tensor,
        failed: torch.Tensor,
        episode_length: torch.Tensor,
        max_episode_length: int,
        terrain_half_size: float | None,
    ) -> Terminations:
        """This step's endings. With the optional front-feet rule it also marks, per environment,
        that the biped has stood in this half (cleared by ``reset``)."""
        self.half_steps += 1
        watched = self.link_mask[skill]
        in_grace = self.half_steps <= self.grace_steps[skill]
        touching = (state.link_contacts & watched).any(-1)
        watched = torch.where(in_grace[:, None], watched & self.grace_mask, watched)
        contact = (state.link_contacts & watched).any(-1)
        front_down = torch.zeros_like(contact)
        if self.cfg.biped_front_feet_end_after_standing:
            biped = skill == self.biped
            front_down = biped & self.stood & state.foot_contact[:, :2].any(-1)
            self.stood |= biped & (state.foot_height[:, :2].min(-1).values >= self.cfg.stood_front_feet)
        orientation = (
            (state.roll.abs() > self.max_roll[skill])
            | (state.pitch < self.min_pitch[skill])
            | (state.pitch > self.max_pitch[skill])
        )
        finite = torch.isfinite(state.base_pos).all(-1) & torch.isfinite(state.joint_vel).all(-1)
        if terrain_half_size is None:
            edge = torch.zeros_like(contact)
        else:
            edge = (state.base_pos[:, :2].abs() > terrain_half_size - EDGE_MARGIN).any(-1)
        return Terminations(
            contact=contact,
            front_feet_down=front_down,
            orientation=orientation,
            invalid=failed | ~finite,
            time_limit=episode_length >= max_episode_length,
            terrain_edge=edge,
            graced_contact=touching & ~contact,
        )


def _group_mask(groups, link_contact_groups: dict[str, list[int]], num_links: int) -> torch.Tensor:
    """(num_links,) bool: the link_contacts columns of the named link groups."""
    mask = torch.zeros(num_links, dtype=torch.bool)
    for group in groups:
        if group not in link_contact_groups:
            raise ValueError(f"unknown link group '{group}' (known: {', '.join(link_contact_groups)})")
        mask[link_contact_groups[group]] = True
    return mask
