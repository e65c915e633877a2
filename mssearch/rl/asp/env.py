"""The action-selection sub-POMDP of paper §V-A as a Gymnasium environment, ``mssearch/ActionSelection-v0``.

Heaps of ``asp_env.heap`` objects (20 by default). The hierarchy's object ranking picks the object of interest
(OOI); the grasp planner supplies q_grasp and the setup's push policy (FSP or the learned one, ``setup.push``)
supplies q_push (-1 for infeasible). Each step the agent picks skip (0), grasp (1) or push (2) for the OOI.

Observation (a dict, ``policies/learned/observations.py``): ``image`` (2, 40, 40) float32, the OOI's height crop
(as in ``mssearch/Push-v0``) and its mask crop; ``scalars`` (5,) float32, (x_rel, y_rel, q_grasp, q_push,
is_target). Reward (paper Eq. 5): +20 when the target is extracted (it lies in the drop region), -10 for an
infeasible choice (which then becomes skip), -1 otherwise (a skip included). After an executed action the scene is
observed again and the ranking starts over; a skip moves on to the next ranked object. The episode terminates on
the rollout's stop criteria (success, the target left the bin, every object skipped) and is truncated after
``asp_env.max_steps`` steps or ``asp_env.max_actions`` executed actions.

Two additions to the paper (``docs/training.md`` and ``docs/decisions.md`` say why):

- the end cost: an episode that *ends* without the target (every object skipped, nothing visible, the target out
  of the bin) also costs -1 for every step left of the budget, as if the agent had spent it; without it skipping
  every object is the return-maximising policy whenever success is unlikely;
- ``is_target``: 1 when the OOI is the object that perception identified as the target (the ranking puts it
  first); without it the same crop and qualities ask for "grasp" when the OOI is the target and for something else
  when it is an occluder.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from mssearch.config import AspEnvConfig
from mssearch.eval.rollout import execute_decision
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.hierarchy import ACTIONS, Decision, HierarchicalPolicy
from mssearch.policies.learned.observations import SCALARS, asp_observation
from mssearch.policies.setups import default_setup, heuristic_policy
from mssearch.seeds import draw_train_seed
from mssearch.sim.factory import make_world
from mssearch.sim.world import World
from mssearch.spec import Experiment, WorldSpec

SUCCESS_REWARD, INFEASIBLE_REWARD, STEP_REWARD = 20.0, -10.0, -1.0


class ActionSelectionEnv(gymnasium.Env):
    """See the module docstring. ``policy`` is the hierarchy whose decisions the agent replaces: its ranking,
    grasp planner and push policy supply the OOI and its qualities (:func:`make_asp_env` builds it with the
    heuristic ASP as the stand-in that ``decide`` needs)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        env: AspEnvConfig,
        world: World,
        policy: HierarchicalPolicy,
        min_target_pixels: int,
        render_mode: str | None = None,
    ) -> None:
        self.settings, self.world, self.policy = env, world, policy
        self.min_target_pixels = min_target_pixels
        self.render_mode = render_mode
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
        self.steps = self.actions = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        fixed = (options or {}).get("scene_seed")
        scene_seed = int(fixed) if fixed is not None else draw_train_seed(self._rng)
        trial = self.world.new_trial(scene_seed, self.settings.heap)
        self.steps = self.actions = 0
        self.policy.begin_episode(scene_seed)
        self._observe_and_rank()
        return self._observation(), {"scene_seed": scene_seed, "target": trial.target_name}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        assert self._scene is not None, "call reset() first"
        choice = ACTIONS[int(action)]
        if self._decision is None:  # nothing visible in the bin: no object to act on
            info = {"choice": choice, "feasible": False, "executed": False, "stop": "no_action"}
            return self._observation(), STEP_REWARD + self._give_up_cost(), True, False, info
        decision = self._decision
        feasible = decision.offers(choice)
        reward = STEP_REWARD if feasible else INFEASIBLE_REWARD
        self.steps += 1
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
            self.steps >= self.settings.max_steps or self.actions >= self.settings.max_actions
        )
        info = {"choice": choice, "feasible": feasible, "executed": executed, "stop": stop}
        return self._observation(), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return self._scene.rgb if self.render_mode == "rgb_array" and self._scene is not None else None

    def close(self) -> None:
        self.world.close()

    # ----------------------------------------------------------------- helpers
    def _give_up_cost(self) -> float:
        """The end cost: an episode that ends without the target costs -1 for every step left of
        ``asp_env.max_steps`` (see the module docstring)."""
        return STEP_REWARD * max(0, self.settings.max_steps - self.steps)

    def _observe_and_rank(self, executed: Decision | None = None, before: SceneObservation | None = None) -> None:
        """Observe the scene and decide for the first ranked object; ``executed`` (with the scene ``before`` it)
        is the decision just executed, for the hierarchy's repeat guard."""
        self._scene = observe(self.world, self.world.render(), self.min_target_pixels)
        if executed is not None and before is not None:
            self.policy.executed(executed, before, self._scene)
        self._ranked = self.policy.rank(self._scene)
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
        return asp_observation(self._scene, decision.ooi, decision.q_grasp, decision.q_push)


def make_asp_env(spec: Experiment | None = None, render_mode: str | None = None) -> ActionSelectionEnv:
    """The ASP env of an experiment (none: every default, as ``gymnasium.make("mssearch/ActionSelection-v0")``
    builds it): ``spec.asp_env`` (the schema's defaults where the command has none), its own world, and the
    hierarchy of the setup with the heuristic ASP standing in for the agent (a learned one would need a trained
    file)."""
    settings = spec.asp_env if spec is not None and spec.asp_env is not None else AspEnvConfig()
    world = spec.world if spec is not None else WorldSpec()
    policy = heuristic_policy(spec.setup if spec is not None else default_setup())
    return ActionSelectionEnv(settings, make_world(world), policy, world.min_target_pixels, render_mode)
