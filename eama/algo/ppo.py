"""Per-team PPO: TorchRL ClipPPOLoss + GAE, one Adam per team, both teams on the same batch.

Choices the paper leaves open (docs/training.md):
- Agent-level episodes. An agent's step t is *live* when (team,"info","alive") is True in the observation
  at t. The step at which it is eliminated is live and its (next) terminated flag is True, so GAE
  bootstraps its value to zero there. Later steps are masked out of every loss term
  (ClipPPOLoss `loss_mask_key`) and out of advantage normalisation; GAE never crosses them
  because their done flag stays True. The root done (episode end) is OR-ed into every agent's
  done/terminated before GAE.
- GAE is computed once per batch with `generalized_advantage_estimate` on precomputed values
  (rollout values for t, one critic pass for t+1): no vmap over the transformer.
- Value normalisation: the critic predicts standardised returns; GAE de-normalises, then the running
  statistics merge this batch's live old values and the old values are standardised, then they merge
  its live targets and the targets are standardised (algo.value_stats=values_and_returns, rl_games'
  prepare_dataset, the authors': the two a merge apart; `returns`: the targets only, both in the same units), clamped to
  +-algo.value_norm_clip both ways as rl_games' normaliser does.
- Advantages are standardised over the whole batch's live agent-steps (as the reference MAT does).
- Critic coefficient in rl_games' convention (the paper's public code): loss = policy + 0.5 * c *
  (v - R)^2, so ClipPPOLoss (c * (v - R)^2) gets 0.5 * algo.critic_coeff.
- Adaptive learning rate (rl_games rule, Table 1 "KL threshold 0.008"): after each mini-epoch,
  with KL = mean over live agent-steps of (r - 1) - log r (non-negative, unlike TorchRL's
  kl_approx, which is also logged), lr /= 1.5 if its mean KL > 2 x threshold, lr *= 1.5 if < threshold / 2, clamped to [lr_min, lr_max].
- Observation statistics (RunningNorm inside the model) are updated AFTER the update with the
  batch's live observations, so the policy that collected the batch is the one the ratio starts at.
"""
from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value.functional import generalized_advantage_estimate

from eama.algo.registry import register_learner
from eama.models import TeamPolicy
from eama.models.normalization import RunningNorm
from eama.models.policy import model_value


def smooth_clamp(x: torch.Tensor, lo: float, hi: float) -> torch.Tensor:
    """rl_games' smooth_clamp (common_losses.py): a sigmoid from lo to hi, through ((lo + hi) / 2, the same)
    with slope 1 there."""
    return torch.sigmoid(4.0 * ((x - lo) / (hi - lo) - 0.5)) * (hi - lo) + lo


class _ClipPPOLoss(ClipPPOLoss):
    """ClipPPOLoss that keeps the last log-ratio and entropy per agent-step, for the live-masked KL,
    entropy and clip fraction that are logged (the library's own average every row, dead agents' too).
    `smooth_bounds` (lo, hi): the clipped surrogate's ratio goes through smooth_clamp instead of a hard
    clamp, as rl_games' smoothed_actor_loss (the authors' yaml: use_smooth_clamp) does; the rest is the library's."""

    smooth_bounds: tuple[float, float] | None = None

    def _log_weight(self, tensordict, adv_shape):
        log_weight, dist, kl_approx, log_is_weight = super()._log_weight(tensordict, adv_shape)
        self._graph_log_weight = log_weight
        self.last_log_weight = log_weight.detach()
        self.last_entropy = dist.entropy().detach()  # analytic for the Gaussian heads
        return log_weight, dist, kl_approx, log_is_weight

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = super().forward(tensordict)
        if self.smooth_bounds is not None:
            ratio = self._graph_log_weight.exp()
            adv = tensordict.get(self.tensor_keys.advantage).reshape(ratio.shape)
            gain = torch.minimum(ratio * adv, smooth_clamp(ratio, *self.smooth_bounds) * adv)
            out.set("loss_objective", self._reduce_loss(-gain, tensordict).squeeze(-1))
        self._graph_log_weight = None  # the graph goes with the step
        return out


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The mean of `x` over the live agent-steps (`mask` True), any trailing singleton dims aside."""
    x = x.reshape(mask.shape[:x.dim()]) if x.dim() < mask.dim() else x
    mask = mask.reshape(x.shape).to(x.dtype)
    return (x * mask).sum() / mask.sum().clamp_min(1)


def masked_kl(log_weight: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """KL(old || new) estimate (r - 1) - log r, r = pi_new / pi_old (Schulman's k3: >= 0, unbiased),
    averaged over live agent-steps."""
    return masked_mean(torch.expm1(log_weight) - log_weight, mask)


@register_learner("ppo")
class TeamPPO:
    """ClipPPOLoss, optimiser, value normaliser and adaptive lr of one team (the team-learner
    contract: eama/algo/registry.py)."""

    def __init__(self, policy: TeamPolicy, algo: Any, lr: float | None = None, frozen: bool = False) -> None:
        # algo: an eama.schema.config.AlgoConfig (not imported: eama.schema.config imports this package's registry)
        self.policy = policy
        self.team = team = policy.team
        self.algo = algo
        self.frozen = frozen
        self.base_lr = self.lr = float(lr if lr is not None else algo.lr)
        self.keys = {
            "obs": (team, "observation"),
            "action": (team, "action"),
            "log_prob": (team, "action_log_prob"),
            "value": (team, "state_value"),
            "advantage": (team, "advantage"),
            "value_target": (team, "value_target"),
            "mask": (team, "info", "alive"),
            "reward": (team, "reward"),
            "done": (team, "done"),
            "terminated": (team, "terminated"),
        }
        # functional=False: the loss calls the (shared) team model directly, so the optimiser
        # below updates exactly the parameters the collector's policy uses.
        self.loss = _ClipPPOLoss(
            policy.actor,
            policy.critic,
            clip_epsilon=algo.clip_epsilon,
            entropy_bonus=algo.entropy_coeff > 0,
            entropy_coeff=algo.entropy_coeff,
            critic_coeff=0.5 * algo.critic_coeff,  # rl_games' 0.5 * c * (v - R)^2: Table 1's c = 2 means it
            normalize_advantage=False,  # done here over the whole batch, live steps only
            clip_value=algo.clip_epsilon if algo.clip_value else None,
            loss_critic_type=algo.loss_critic_type,
            functional=False,
        )
        k = self.keys
        self.loss.set_keys(
            action=k["action"], sample_log_prob=k["log_prob"], value=k["value"], reward=k["reward"],
            done=k["done"], terminated=k["terminated"], advantage=k["advantage"], value_target=k["value_target"],
        )
        self.loss.loss_mask_key = k["mask"]
        self.loss.smooth_bounds = (1.0 - algo.clip_epsilon, 1.0 + algo.clip_epsilon) if algo.smooth_clamp else None
        self.device = next(policy.model.parameters()).device  # the model's: statistics live beside it
        self.value_norm = RunningNorm(1, clip=self.algo.value_norm_clip).to(self.device)
        self.optimizer = self._make_optimizer()
        self._dropped = 0  # return targets left out of the statistics by the last prepare
        self.last_explained_variance = float("nan")  # of the last prepared batch's critic

    # -- state -------------------------------------------------------------------------------
    def _make_optimizer(self) -> torch.optim.Adam:
        # foreach: one kernel per op over all parameters (the per-tensor loop is the CPU default)
        return torch.optim.Adam(self.policy.model.parameters(), lr=self.lr, foreach=True)

    def reset_optimizer(self) -> None:
        """Fresh Adam state, learning rate and return statistics (curriculum stage switch)."""
        self.lr = self.base_lr
        self.optimizer = self._make_optimizer()
        self.value_norm = RunningNorm(1, clip=self.algo.value_norm_clip).to(self.device)

    def state_dict(self) -> dict:
        return {"optimizer_state": self.optimizer.state_dict(), "value_norm_state": self.value_norm.state_dict(),
                "lr": self.lr}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer_state"])
        self.value_norm.load_state_dict(state["value_norm_state"])
        self.set_lr(state["lr"])

    def set_lr(self, lr: float) -> None:
        self.lr = float(lr)
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr

    # -- the team-learner contract (eama/algo/registry.py) ------------------------------------
    def prepare(self, data: TensorDictBase) -> dict[str, float]:
        """Advantages and value targets of the batch as collected (before any team's update)."""
        self._dropped = self.compute_advantages(data)
        return {"explained_variance": self.last_explained_variance}

    def train(self, data: TensorDictBase) -> dict[str, float]:
        """The PPO mini-epochs, then the observation statistics (after: the ratio starts at the
        policy that collected the batch)."""
        out = self.update(data)
        # rows with NaN/inf left out of the return and observation statistics (0 in a healthy run)
        out["nonfinite_rows"] = float(self._dropped + self.update_obs_norm(data))
        return out

    # -- advantages ----------------------------------------------------------------------------
    def _denorm(self, v: torch.Tensor) -> torch.Tensor:
        """A critic output (standardised units) in return units; clamped first, as rl_games' denorm is."""
        return self.value_norm.destandardize(v) if self.algo.value_norm else v

    def _norm(self, v: torch.Tensor) -> torch.Tensor:
        """Returns (or old values) in standardised units, clamped to +-value_norm_clip (rl_games' RunningMeanStd)."""
        return self.value_norm(v) if self.algo.value_norm else v

    @torch.no_grad()
    def compute_advantages(self, data: TensorDictBase) -> int:
        """Write advantage, value_target (normalised units) and the live mask into `data` [B, T].

        Needs (team, observation/state_value/alive) and ("next", team, reward/done/terminated/observation),
        ("next", "done"/"terminated") at the root. Returns how many return targets holding NaN/inf
        were left out of the value statistics (0 in a healthy run; a non-finite old value makes its
        target non-finite, so its row counts once).
        """
        k = self.keys
        dropped = 0
        nxt = data.get("next")
        alive = data.get(k["mask"]).bool()  # [B, T, n, 1]
        shape = alive.shape
        root_done = nxt.get("done").reshape(*shape[:2], 1, 1).expand(shape)
        root_term = nxt.get("terminated", nxt.get("done")).reshape(*shape[:2], 1, 1).expand(shape)
        done = nxt.get(k["done"]).bool() | root_done
        terminated = nxt.get(k["terminated"]).bool() | root_term
        reward = nxt.get(k["reward"]).to(torch.float32) * self.algo.reward_scale
        value = self._denorm(data.get(k["value"]))
        next_value = self._denorm(model_value(self.policy.model, nxt.get(k["obs"])))
        # At a cut (done, not terminated: the ring's end under a truncating timeout, a diverged world) the state
        # after the step is out of the ring or a respawn, states the critic never learns: bootstrap from the
        # value before the step, r + gamma V(s_t), as rl_games' value_bootstrap (what the authors ran) does
        # (algo.truncation_bootstrap=before, the default).
        if self.algo.truncation_bootstrap == "before":  # "after": TorchRL's gamma V(s_t+1), eama's until 2026-12-24
            next_value = torch.where(done & ~terminated, value, next_value)
        # GAE along time: move the agent dim before time ([B, n, T, 1], time_dim=-2).
        t = lambda x: x.transpose(1, 2)  # noqa: E731
        adv, target = generalized_advantage_estimate(
            self.algo.gamma, self.algo.lmbda, t(value), t(next_value), t(reward), t(done), t(terminated), time_dim=-2
        )
        adv, target = t(adv), t(target)
        live = alive
        if self.algo.value_norm and live.any():
            old_value = data.get(k["value"])
            if self.algo.value_stats == "values_and_returns":  # rl_games: values in the units after their merge
                self.value_norm.update(value[live].unsqueeze(-1))  # a non-finite value makes its target so: counted there
                data.set(k["value"], self._norm(value).to(old_value.dtype))
            dropped = self.value_norm.update(target[live].unsqueeze(-1))
            if self.algo.value_stats == "returns":
                data.set(k["value"], self._norm(value).to(old_value.dtype))
        # both in the final units (rl_games' old values sit in the units before the returns' merge)
        self.last_explained_variance = self.explained_variance(self._norm(value), self._norm(target), alive.bool())
        if self.algo.normalize_advantage and live.sum() > 1:
            a = adv[live]
            adv = (adv - a.mean()) / (a.std() + 1e-8)
        adv = torch.where(live, adv, torch.zeros_like(adv))
        data.set(k["advantage"], adv)
        data.set(k["value_target"], self._norm(target))
        data.set(("next", *k["done"]), done)
        data.set(("next", *k["terminated"]), terminated)
        return dropped

    @staticmethod
    def explained_variance(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> float:
        p, y = pred[mask], target[mask]
        if y.numel() < 2:
            return float("nan")
        return float(1.0 - (y - p).var() / (y.var() + 1e-8))

    # -- update --------------------------------------------------------------------------------
    def update(self, data: TensorDictBase, generator: torch.Generator | None = None) -> dict[str, float]:
        """PPO mini-epochs on `data` (any batch shape; flattened to env-steps). Returns mean diagnostics."""
        k = self.keys
        flat = data.select(k["obs"], k["action"], k["log_prob"], k["value"], k["advantage"], k["value_target"],
                           k["mask"]).reshape(-1)
        n = flat.shape[0]
        mb = self.algo.minibatch_size
        if mb > n:
            raise ValueError(f"algo.minibatch_size={mb} is larger than the batch ({n} env-steps)")
        stats: dict[str, list[float]] = {}
        model = self.policy.model
        params = [p for p in model.parameters() if p.requires_grad]
        skipped = 0
        for _ in range(self.algo.mini_epochs):
            perm = torch.randperm(n, generator=generator).to(self.device)  # drawn on the CPU: one order on any device
            kls = []
            for i in range(n // mb):  # the remainder (< one minibatch) is dropped this mini-epoch
                batch = flat[perm[i * mb:(i + 1) * mb]]
                out = self.loss(batch)
                total = out["loss_objective"] + out.get("loss_critic", 0.0) + out.get("loss_entropy", 0.0)
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(params, self.algo.max_grad_norm)
                if torch.isfinite(total) and torch.isfinite(grad_norm):
                    self.optimizer.step()
                else:  # never apply a non-finite step: the weights (and checkpoints) stay finite
                    skipped += 1
                live = batch.get(k["mask"])
                lw = self.loss.last_log_weight
                kl = float(masked_kl(lw, live))
                kls.append(kl)
                stats.setdefault("kl", []).append(kl)
                stats.setdefault("policy_entropy", []).append(float(masked_mean(self.loss.last_entropy, live)))
                clipped = (lw.clamp(*self.loss._clip_bounds) != lw).to(lw.dtype)
                stats.setdefault("clip_fraction", []).append(float(masked_mean(clipped, live)))
                for key in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx"):
                    if key in out.keys():
                        stats.setdefault(key, []).append(float(out[key].detach()))
                stats.setdefault("loss_total", []).append(float(total.detach()))
                stats.setdefault("grad_norm", []).append(float(grad_norm))
            if self.algo.lr_schedule == "adaptive" and kls:
                kl = sum(kls) / len(kls)
                if kl > 2.0 * self.algo.kl_threshold:
                    self.set_lr(max(self.lr / 1.5, self.algo.lr_min))
                elif kl < 0.5 * self.algo.kl_threshold:
                    self.set_lr(min(self.lr * 1.5, self.algo.lr_max))
        res = {key: sum(v) / len(v) for key, v in stats.items()}
        res["lr"] = self.lr
        res["nonfinite_steps"] = float(skipped)  # minibatch steps skipped for a non-finite loss or gradient
        return res

    @torch.no_grad()
    def update_obs_norm(self, data: TensorDictBase) -> int:
        obs = data.get(self.keys["obs"])
        live = data.get(self.keys["mask"]).bool().squeeze(-1)
        return self.policy.model.obs_norm.update(obs[live])

