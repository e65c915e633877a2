"""The action-selection sub-POMDP of paper §V-A as a Gymnasium environment, ``mssearch/ActionSelection-v0``.

Heaps of ``heap`` objects (20 by default). The hierarchy's object ranking picks the object of interest (OOI);
the grasp planner supplies q_grasp and the setup's push policy (FSP or the learned one, ``setup.push``) supplies
q_push (-1 for infeasible). Each step the agent picks skip (0), grasp (1) or push (2) for the OOI.

Observation (a dict): ``image`` (2, 40, 40) float32 — the OOI's height crop (as in ``mssearch/Push-v0``) and its
mask crop; ``scalars`` (5,) float32 — (x_rel, y_rel, q_grasp, q_push, is_target). Reward (paper Eq. 5): +20
when the target is extracted (it lies in the drop region), -10 for an infeasible choice (which then becomes skip),
-1 otherwise (a skip included). After an executed action the scene is observed again and the ranking starts over; a skip
moves on to the next ranked object. The episode terminates on the rollout's stop criteria (success, the target
left the bin, every object skipped) and is truncated after ``max_steps`` steps or ``eval.max_actions`` executed
actions.

End cost (``train.asp_end_cost``, on by default; not in the paper): an episode that *ends* without the target
(every object skipped, nothing visible, the target out of the bin) also costs -1 for every step left of the
budget, as if the agent had spent it. Without it, skipping every object is the return-maximising policy whenever
success is unlikely: it ends the episode after ~N skips (-N) where trying costs -1 per step for 25 steps. The DQN
trained without it (the first shipped ASP) learned exactly that: it skipped 99% of the objects in setup 3.
``train.asp_end_cost=false`` restores the paper's reward.

Skip reward (``train.asp_skip_reward``; -1 by default, the paper's): in evaluation a skip is free, only executed
actions count towards the 25-action limit and the "within 17 actions" score, but under Eq. 5 skipping an occluder
on the way to one that can be grasped costs a step, so a push (one step, feasible for almost every object) beats
skip-then-grasp (two steps) unless the push is clearly worse. ``asp_skip_reward=0`` makes skips free here too:
a step that costs is then every choice but a skip, ``asp_max_steps`` and the end cost count those steps, and an
episode stays bounded (a skip moves down the ranking, which ends with ``no_action``).

``is_target`` (not in the paper's observation): 1 when the OOI is the object that perception identified as the
target (the Siamese network's stand-in; the ranking puts it first), else 0. The hierarchy knows this, and without
it the observation is aliased: the same crop and qualities ask for "grasp" (+20) when the OOI is the target and
for something else when it is an occluder, and the ranking position that tells them apart is not observed. The
DQN trained without it on heaps of 10 (with the end cost) reached 15% success where the heuristic ASP reached 40%
on the same 20 evaluation heaps; its Q values hardly depended on q_grasp.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from mssearch.eval.rollout import execute_decision
from mssearch.perception.crops import crop_size_for, mask_centre, mask_observation, relative_coordinates
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.hierarchy import ACTIONS, Decision, HeuristicAsp, make_policy
from mssearch.rl.files import env_config
from mssearch.rl.push_env import height_crop
from mssearch.seeds import draw_train_seed
from mssearch.sim.factory import make_world

SUCCESS_REWARD, INFEASIBLE_REWARD, STEP_REWARD = 20.0, -10.0, -1.0
SCALARS = 5  # x_rel, y_rel, q_grasp, q_push, is_target
SCALAR_Q_GRASP, SCALAR_IS_TARGET = 2, 4


def episode_step_limit(train: Any, heap: int) -> int:
    """The most steps an episode can take: ``asp_max_steps``, and with free skips (``asp_skip_reward=0``) as many
    skips as there are objects after each of them and at the start."""
    if train.asp_skip_reward != 0.0:
        return train.asp_max_steps
    return train.asp_max_steps + heap * (train.asp_max_steps + 1)


class ActionSelectionEnv(gymnasium.Env):
    """See the module docstring. ``overrides`` are dotted keys of the root config."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, config: Any = None, render_mode: str | None = None, **overrides: Any) -> None:
        cfg = env_config(config, overrides)
        self.cfg = cfg
        self.render_mode = render_mode
        self.world = make_world(cfg)
        # The agent is the ASP: the setup's own (a learned one would need a trained file) is not loaded. The
        # heuristic stands in for decide(), whose choice step() replaces with the agent's.
        self.policy = make_policy(cfg, asp=HeuristicAsp(cfg.asp.grasp_threshold, cfg.asp.push_threshold))
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0.0, 1.0, (2, 40, 40), np.float32),
                "scalars": spaces.Box(-1.0, 1.0, (SCALARS,), np.float32),
            }
        )
        self.action_space = spaces.Discrete(3)
        self._rng = np.random.default_rng()
        self._scene: SceneObservation | None = None
        self._ranked: list[int] = []
        self._decision: Decision | None = None
        self.steps = self.actions = self.spent = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        fixed = (options or {}).get("scene_seed")
        scene_seed = int(fixed) if fixed is not None else draw_train_seed(self._rng)
        trial = self.world.new_trial(scene_seed, self.cfg.heap)
        self.steps = self.actions = self.spent = 0
        self.policy.begin_episode()
        self._observe_and_rank()
        return self._observation(), {"scene_seed": scene_seed, "target": trial.target_name}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        assert self._scene is not None, "call reset() first"
        choice = ACTIONS[int(action)]
        if self._decision is None:  # nothing visible in the bin: no object to act on
            info = {"choice": choice, "feasible": False, "executed": False, "stop": "no_action"}
            return self._observation(), STEP_REWARD + self._give_up_cost(), True, False, info
        decision = self._decision
        feasible = (
            choice == "skip"
            or (choice == "grasp" and decision.grasp is not None)
            or (choice == "push" and decision.push is not None)
        )
        skip_reward = self.cfg.train.asp_skip_reward
        reward = (skip_reward if choice == "skip" else STEP_REWARD) if feasible else INFEASIBLE_REWARD
        self.steps += 1
        self.spent += choice != "skip" or skip_reward != 0.0  # the steps that count (see the module docstring)
        executed = False
        if feasible and choice != "skip":
            decision.action = choice
            outcome = execute_decision(self.world, decision)
            executed = outcome.executed
        stop = None
        if executed:
            self.actions += 1
            if self.world.target_in_drop_region():
                reward, stop = SUCCESS_REWARD, "success"
            elif self.world.target_left_bin():
                stop = "target_left_bin"
            else:
                self._observe_and_rank(decision, self._scene)
        else:
            self._ranked.pop(0)  # a skip (chosen, infeasible or refused) moves on to the next object
            if self._ranked:
                self._decide()
            else:
                stop = "no_action"
        if stop is not None and stop != "success":
            reward += self._give_up_cost()
        terminated = stop is not None
        truncated = not terminated and (
            self.spent >= self.cfg.train.asp_max_steps or self.actions >= self.cfg.eval.max_actions
        )
        info = {"choice": choice, "feasible": feasible, "executed": executed, "stop": stop}
        return self._observation(), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return self._scene.rgb if self.render_mode == "rgb_array" and self._scene is not None else None

    def close(self) -> None:
        self.world.close()

    # ----------------------------------------------------------------- helpers
    def _give_up_cost(self) -> float:
        """With ``train.asp_end_cost``, an episode that ends without the target costs -1 for every step left of
        ``train.asp_max_steps`` (steps that count: see the module docstring); 0 otherwise (the paper's reward
        alone)."""
        if not self.cfg.train.asp_end_cost:
            return 0.0
        return STEP_REWARD * max(0, self.cfg.train.asp_max_steps - self.spent)

    def _observe_and_rank(self, executed: Decision | None = None, before: SceneObservation | None = None) -> None:
        """Observe the scene and decide for the first ranked object; ``executed`` (with the scene ``before`` it)
        is the decision just executed, for the hierarchy's repeat guard."""
        self._scene = observe(self.world, self.world.render(), self.cfg.perception.min_target_pixels)
        if executed is not None and before is not None:
            self.policy.executed(executed, before, self._scene)
        self._ranked = self.policy.ranking(self._scene)
        if self._ranked:
            self._decide()
        else:
            self._decision = None

    def _decide(self) -> None:
        assert self._scene is not None
        self._decision = self.policy.decide(self._scene, self._ranked[0])

    def _observation(self) -> dict:
        if self._scene is None or self._decision is None:
            return {"image": np.zeros((2, 40, 40), np.float32), "scalars": np.array([0, 0, -1, -1, 0], np.float32)}
        decision = self._decision
        return asp_observation(
            self._scene, decision.ooi, decision.q_grasp, decision.q_push, self.cfg.push_env.height_scale
        )


def asp_observation(scene: SceneObservation, ooi: int, q_grasp: float, q_push: float, height_scale: float) -> dict:
    """The observation of paper §V-A for object ``ooi``: height and mask crops, (x_rel, y_rel, q_grasp, q_push),
    and whether perception identified ``ooi`` as the target (see the module docstring)."""
    mask = scene.masks[ooi]
    centre = mask_centre(mask)
    heights = height_crop(scene, centre, height_scale)[0]
    mask_crop = mask_observation(mask, centre, crop_size_for(scene.depth.shape[1]))
    x_rel, y_rel = relative_coordinates(centre, scene.depth.shape[1], scene.depth.shape[0])
    return {
        "image": np.stack([heights, mask_crop]).astype(np.float32),
        "scalars": np.array([x_rel, y_rel, q_grasp, q_push, float(ooi == scene.perception.target)], np.float32),
    }
