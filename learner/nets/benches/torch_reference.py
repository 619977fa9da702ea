#!/usr/bin/env python3
"""PyTorch reference rate for the nets `update` bench: one DreamerV3 update as dreamerv3-torch
(github.com/NM512/dreamerv3-torch) computes it, at the sizes of a nets preset, on one thread.

dreamerv3-torch cannot be imported here (no checkout is reachable and vendoring it is not allowed),
so this is a re-implementation of its update's computation, written from its structure:
  world model  ConvEncoder (Conv2dSame = F.pad + conv, ChLayerNorm, SiLU) + symlog MLP encoder,
               RSSM.observe as a Python scan of obs_step (full img_step incl. prior head per step,
               `torch.sum(is_first) > 0` check per step), torch.distributions OneHot/Independent
               KL, ConvDecoder (MSE), reward DiscDist (255 bins, explicit two-hot), cont Bernoulli,
               Adam + clip_grad_norm_, losses read to the host for the metrics;
  behaviour    15-step imagination from all B*T posteriors with the actor's graph (straight-
               through one-hot actions), reward/cont heads over the imagined states, critic mode,
               lambda-return scan, actor re-evaluated for entropy and log-prob (REINFORCE), the
               RewardEMA percentiles, critic + slow-critic two-hot losses, the two optimisers.
Channels and extras match the nets model: a 4-channel 64x64 input (RGB + affordance map) and the
`obs_reward` MLP encoder; the LS-Imagine-only heads (jump, intrinsic, interval) are absent, so this
is the pure-DreamerV3 update (compare with nets' `no_long_term`/`no_intrinsic` row too).

  deploy/bench-torch.sh --preset cpu [--set model.deter=256] [--batch 8] [--iters 3]
"""
import argparse
import math
import resource
import time
import tomllib
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import distributions as torchd
from torch import nn

# The nets defaults (common/src/config/mod.rs, Config::default) that sizes come from.
DEFAULTS = {
    "model": dict(deter=512, hidden=512, stoch=32, classes=32, units=512, layers=2, critic_layers=2,
                  cnn_depth=32, mlp_enc_units=256, mlp_enc_layers=2, unimix=0.01),
    "replay": dict(batch=16, seq_len=32),
    "behaviour": dict(horizon=15, gamma=0.997, lambda_=0.95),
}
ACTIONS = 12
BINS = 255


def load_sizes(root, preset, sets):
    cfg = {k: dict(v) for k, v in DEFAULTS.items()}
    text = (Path(root) / "common" / "presets" / f"{preset}.toml").read_text()
    for section, values in tomllib.loads(text).items():
        if section in cfg:
            cfg[section].update({k: v for k, v in values.items() if k in cfg[section]})
    for s in sets:
        key, _, value = s.partition("=")
        section, _, name = key.partition(".")
        if section not in cfg or name not in cfg[section]:
            raise SystemExit(f"torch_reference: unknown size {key!r}; known: "
                             + ", ".join(f"{s}.{n}" for s in cfg for n in cfg[s]))
        cfg[section][name] = type(cfg[section][name])(value)
    return cfg


def symlog(x):
    return torch.sign(x) * torch.log(torch.abs(x) + 1.0)


def symexp(x):
    return torch.sign(x) * (torch.exp(torch.abs(x)) - 1.0)


def mlp_layers(inp, units, layers):
    mods = []
    for _ in range(layers):
        mods += [nn.Linear(inp, units, bias=False), nn.LayerNorm(units, eps=1e-3), nn.SiLU()]
        inp = units
    return nn.Sequential(*mods), inp


class OneHotDist(torchd.one_hot_categorical.OneHotCategorical):
    """Unimixed one-hot categorical with straight-through samples (dreamerv3-torch tools)."""

    def __init__(self, logits, unimix_ratio=0.0):
        if unimix_ratio > 0.0:
            probs = F.softmax(logits, dim=-1)
            probs = probs * (1.0 - unimix_ratio) + unimix_ratio / probs.shape[-1]
            logits = torch.log(probs)
        super().__init__(logits=logits, validate_args=False)

    def mode(self):
        _mode = F.one_hot(torch.argmax(super().logits, axis=-1), super().logits.shape[-1])
        return _mode.detach() + super().logits - super().logits.detach()

    def sample(self, sample_shape=()):
        sample = super().sample(sample_shape).detach()
        probs = self._categorical.probs
        return sample + probs - probs.detach()


class DiscDist:
    """Symlog two-hot over 255 bins (dreamerv3-torch tools.DiscDist, bins made per call)."""

    def __init__(self, logits, low=-20.0, high=20.0):
        self.logits = logits
        self.probs = torch.softmax(logits, -1)
        self.buckets = torch.linspace(low, high, steps=BINS, device=logits.device)

    def mode(self):
        return symexp(torch.sum(self.probs * self.buckets, dim=-1, keepdim=True))

    def log_prob(self, x):
        x = symlog(x)
        below = torch.sum((self.buckets <= x[..., None]).to(torch.int32), dim=-1) - 1
        above = BINS - torch.sum((self.buckets > x[..., None]).to(torch.int32), dim=-1)
        below = torch.clip(below, 0, BINS - 1)
        above = torch.clip(above, 0, BINS - 1)
        equal = below == above
        to_below = torch.where(equal, 1, torch.abs(self.buckets[below] - x))
        to_above = torch.where(equal, 1, torch.abs(self.buckets[above] - x))
        total = to_below + to_above
        target = (F.one_hot(below, BINS) * (to_above / total)[..., None]
                  + F.one_hot(above, BINS) * (to_below / total)[..., None])
        log_pred = self.logits - torch.logsumexp(self.logits, -1, keepdim=True)
        return (target.squeeze(-2) * log_pred).sum(-1)


class Bernoulli:
    def __init__(self, logits):
        self.logits = logits
        self.mean = torch.sigmoid(logits)

    def log_prob(self, x):
        return (-F.softplus(self.logits) * (1 - x) - F.softplus(-self.logits) * x).sum(-1)


class Head(nn.Module):
    def __init__(self, inp, out, units, layers):
        super().__init__()
        self.layers, d = mlp_layers(inp, units, layers)
        self.out = nn.Linear(d, out)

    def forward(self, x):
        return self.out(self.layers(x))


class ChLayerNorm(nn.Module):
    def __init__(self, ch):
        super().__init__()
        self.norm = nn.LayerNorm(ch, eps=1e-3)

    def forward(self, x):
        return self.norm(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


class Conv2dSame(nn.Conv2d):
    def forward(self, x):
        # k4 s2 "same" on an even input: pad 1 left/top, 1 right/bottom.
        pad = max((math.ceil(x.shape[-1] / 2) - 1) * 2 + 4 - x.shape[-1], 0)
        x = F.pad(x, [pad // 2, pad - pad // 2, pad // 2, pad - pad // 2])
        return F.conv2d(x, self.weight, self.bias, self.stride)


class Encoder(nn.Module):
    def __init__(self, m, in_ch=4):
        super().__init__()
        layers, cin = [], in_ch
        for i in range(4):
            cout = m["cnn_depth"] * 2**i
            layers += [Conv2dSame(cin, cout, 4, 2, bias=False), ChLayerNorm(cout), nn.SiLU()]
            cin = cout
        self.cnn = nn.Sequential(*layers)
        self.mlp, mlp_out = mlp_layers(1, m["mlp_enc_units"], m["mlp_enc_layers"])
        self.outdim = cin * 16 + (mlp_out if m["mlp_enc_layers"] else 0)
        self.use_mlp = m["mlp_enc_layers"] > 0

    def forward(self, image, obs_reward):
        x = image.reshape((-1,) + tuple(image.shape[-3:])).permute(0, 3, 1, 2)
        x = self.cnn(x)
        x = x.reshape(list(image.shape[:-3]) + [-1])
        if self.use_mlp:
            x = torch.cat([x, self.mlp(symlog(obs_reward[..., None]))], -1)
        return x


class Decoder(nn.Module):
    def __init__(self, feat, m, out_ch=4):
        super().__init__()
        self.top = m["cnn_depth"] * 8
        self.linear = nn.Linear(feat, self.top * 16)
        layers, cin = [], self.top
        for i in range(4):
            last = i == 3
            cout = out_ch if last else cin // 2
            layers.append(nn.ConvTranspose2d(cin, cout, 4, 2, padding=1, output_padding=0, bias=last))
            if not last:
                layers += [ChLayerNorm(cout), nn.SiLU()]
            cin = cout
        self.layers = nn.Sequential(*layers)

    def forward(self, feat):
        x = self.linear(feat).reshape([-1, 4, 4, self.top]).permute(0, 3, 1, 2)
        x = self.layers(x)
        return x.reshape(feat.shape[:-1] + x.shape[1:]).permute(0, 1, 3, 4, 2)


class Rssm(nn.Module):
    def __init__(self, m, embed):
        super().__init__()
        self.stoch, self.classes, self.deter_dim = m["stoch"], m["classes"], m["deter"]
        sc, h, d = m["stoch"] * m["classes"], m["hidden"], m["deter"]
        self.unimix = m["unimix"]
        self.inp, _ = mlp_layers(sc + ACTIONS, h, 1)
        self.gru = nn.Linear(h + d, 3 * d, bias=False)
        self.gru_norm = nn.LayerNorm(3 * d, eps=1e-3)
        self.img_out, _ = mlp_layers(d, h, 1)
        self.obs_out, _ = mlp_layers(d + embed, h, 1)
        self.ims_stat = nn.Linear(h, sc)
        self.obs_stat = nn.Linear(h, sc)
        self.W = nn.Parameter(torch.zeros(1, d))

    def dist(self, state):
        return torchd.independent.Independent(OneHotDist(state["logit"], self.unimix), 1)

    def feat(self, state):
        return torch.cat([state["stoch"].reshape(list(state["stoch"].shape[:-2]) + [-1]), state["deter"]], -1)

    def stats(self, x, layer):
        x = layer(x)
        return {"logit": x.reshape(list(x.shape[:-1]) + [self.stoch, self.classes])}

    def initial(self, n):
        deter = torch.tanh(self.W).repeat(n, 1)
        stats = self.stats(self.img_out(deter), self.ims_stat)
        return {"deter": deter, "stoch": self.dist(stats).mode(), "logit": torch.zeros_like(stats["logit"])}

    def img_step(self, prev, action):
        action = action * (1.0 / torch.clip(torch.abs(action), min=1.0)).detach()
        x = self.inp(torch.cat([prev["stoch"].reshape(list(prev["stoch"].shape[:-2]) + [-1]), action], -1))
        parts = self.gru_norm(self.gru(torch.cat([x, prev["deter"]], -1)))
        reset, cand, update = torch.split(parts, [self.deter_dim] * 3, -1)
        reset = torch.sigmoid(reset)
        cand = torch.tanh(reset * cand)
        update = torch.sigmoid(update - 1)
        deter = update * cand + (1 - update) * prev["deter"]
        stats = self.stats(self.img_out(deter), self.ims_stat)
        return {"stoch": self.dist(stats).sample(), "deter": deter, **stats}

    def obs_step(self, prev, action, embed, is_first):
        action = action * (1.0 / torch.clip(torch.abs(action), min=1.0)).detach()
        if torch.sum(is_first) > 0:
            f = is_first[:, None]
            action = action * (1.0 - f)
            init = self.initial(len(is_first))
            prev = {k: v * (1.0 - f.reshape(f.shape + (1,) * (v.dim() - 2))) + init[k] * f.reshape(f.shape + (1,) * (v.dim() - 2))
                    for k, v in prev.items()}
        prior = self.img_step(prev, action)
        stats = self.stats(self.obs_out(torch.cat([prior["deter"], embed], -1)), self.obs_stat)
        post = {"stoch": self.dist(stats).sample(), "deter": prior["deter"], **stats}
        return post, prior

    def observe(self, embed, action, is_first):
        swap = lambda x: x.transpose(0, 1)
        embed, action, is_first = swap(embed), swap(action), swap(is_first)
        state = self.initial(action.shape[1])
        posts, priors = [], []
        for t in range(action.shape[0]):
            state, prior = self.obs_step(state, action[t], embed[t], is_first[t])
            posts.append(state)
            priors.append(prior)
        stack = lambda seq: {k: swap(torch.stack([s[k] for s in seq], 0)) for k in seq[0]}
        return stack(posts), stack(priors)

    def kl_loss(self, post, prior, free=1.0, dyn_scale=0.5, rep_scale=0.1):
        kld = torchd.kl.kl_divergence
        sg = lambda x: {k: v.detach() for k, v in x.items()}
        rep = kld(self.dist(post), self.dist(sg(prior)))
        dyn = kld(self.dist(sg(post)), self.dist(prior))
        rep_loss = torch.mean(torch.clip(rep, min=free))
        dyn_loss = torch.mean(torch.clip(dyn, min=free))
        return dyn_scale * dyn_loss + rep_scale * rep_loss, rep, dyn_loss, rep_loss


class Optimizer:
    def __init__(self, params, lr, eps, clip):
        self.params = list(params)
        self.opt = torch.optim.Adam(self.params, lr=lr, eps=eps)
        self.clip = clip

    def __call__(self, loss):
        loss.backward()
        norm = torch.nn.utils.clip_grad_norm_(self.params, self.clip)
        self.opt.step()
        self.opt.zero_grad()
        return {"loss": loss.detach().cpu().numpy(), "grad_norm": norm.cpu().numpy()}


def tensorstats(x):
    return {k: getattr(torch, k)(x.float()).item() for k in ("mean", "std", "min", "max")}


class WorldModel(nn.Module):
    def __init__(self, m):
        super().__init__()
        self.encoder = Encoder(m)
        self.dynamics = Rssm(m, self.encoder.outdim)
        feat = m["stoch"] * m["classes"] + m["deter"]
        self.decoder = Decoder(feat, m)
        self.reward = Head(feat, BINS, m["units"], m["layers"])
        self.cont = Head(feat, 1, m["units"], m["layers"])
        self.opt = Optimizer(self.parameters(), 1e-4, 1e-8, 1000.0)

    def train_step(self, data):
        self.requires_grad_(True)
        image = data["image"].float() / 255.0 - 0.5
        embed = self.encoder(image, data["reward"])
        post, prior = self.dynamics.observe(embed, data["action"], data["is_first"])
        kl_loss, kl_value, dyn_loss, rep_loss = self.dynamics.kl_loss(post, prior)
        feat = self.dynamics.feat(post)
        losses = {
            "image": -torch.mean(-((self.decoder(feat) - image) ** 2).sum((-3, -2, -1))),
            "reward": -torch.mean(DiscDist(self.reward(feat)).log_prob(data["reward"][..., None])),
            "cont": -torch.mean(Bernoulli(self.cont(feat)).log_prob(data["cont"][..., None])),
        }
        model_loss = sum(losses.values()) + kl_loss
        metrics = self.opt(model_loss)
        self.requires_grad_(False)
        metrics.update({f"{k}_loss": v.detach().cpu().numpy() for k, v in losses.items()})
        metrics["kl"] = torch.mean(kl_value).item()
        metrics["prior_ent"] = torch.mean(self.dynamics.dist(prior).entropy()).item()
        metrics["post_ent"] = torch.mean(self.dynamics.dist(post).entropy()).item()
        return {k: v.detach() for k, v in post.items()}, metrics


class Behaviour(nn.Module):
    def __init__(self, m, b, wm):
        super().__init__()
        feat = m["stoch"] * m["classes"] + m["deter"]
        self.wm, self.b, self.unimix = wm, b, m["unimix"]
        self.actor = Head(feat, ACTIONS, m["units"], m["layers"])
        self.value = Head(feat, BINS, m["units"], m["critic_layers"])
        self.slow = Head(feat, BINS, m["units"], m["critic_layers"])
        self.slow.load_state_dict(self.value.state_dict())
        self.slow.requires_grad_(False)
        self.actor_opt = Optimizer(self.actor.parameters(), 3e-5, 1e-5, 100.0)
        self.value_opt = Optimizer(self.value.parameters(), 3e-5, 1e-5, 100.0)
        self.ema = torch.zeros(2)
        self.ema_q = torch.tensor([0.05, 0.95])

    def policy(self, feat):
        return OneHotDist(self.actor(feat), self.unimix)

    def imagine(self, start):
        dyn = self.wm.dynamics
        state = {k: v.reshape([-1] + list(v.shape[2:])) for k, v in start.items()}
        states, feats, actions = [state], [], []
        for _ in range(self.b["horizon"]):
            feat = dyn.feat(state)
            action = self.policy(feat.detach()).sample()
            state = dyn.img_step(state, action)
            feats.append(feat)
            actions.append(action)
            states.append(state)
        stack = lambda seq: torch.stack(seq, 0)
        imag_state = {k: stack([s[k] for s in states[:-1]]) for k in states[0]}
        return stack(feats), imag_state, stack(actions)

    def train_step(self, start):
        with torch.no_grad():
            for s, d in zip(self.value.parameters(), self.slow.parameters()):
                d.data = 0.02 * s.data + 0.98 * d.data
        self.actor.requires_grad_(True)
        dyn = self.wm.dynamics
        imag_feat, imag_state, imag_action = self.imagine(start)
        reward = DiscDist(self.wm.reward(dyn.feat(imag_state))).mode()
        actor_ent = self.policy(imag_feat).entropy()
        dyn.dist(imag_state).entropy()  # state_ent: computed by the reference, used only with actor_state_entropy > 0
        discount = self.b["gamma"] * Bernoulli(self.wm.cont(dyn.feat(imag_state))).mean
        value = DiscDist(self.value(imag_feat)).mode()
        # tools.lambda_return: a reverse scan over the horizon.
        next_values = torch.cat([value[1:-1], value[-1][None]], 0)
        inputs = reward[:-1] + discount[:-1] * next_values * (1 - self.b["lambda_"])
        agg, target = value[-1], []
        for t in reversed(range(inputs.shape[0])):
            agg = inputs[t] + discount[:-1][t] * self.b["lambda_"] * agg
            target.append(agg)
        target = torch.stack(target[::-1], 0)
        weights = torch.cumprod(torch.cat([torch.ones_like(discount[:1]), discount[:-1]], 0), 0).detach()
        base = value[:-1]
        policy = self.policy(imag_feat.detach())
        actor_ent = policy.entropy()
        q = torch.quantile(target.detach().flatten(), self.ema_q)
        self.ema = 0.01 * q + 0.99 * self.ema
        offset, scale = self.ema[0], torch.clip(self.ema[1] - self.ema[0], min=1.0)
        normed_target = (target - offset) / scale
        metrics = {"normed_target": tensorstats(normed_target), "adv": tensorstats(normed_target - (base - offset) / scale)}
        actor_target = policy.log_prob(imag_action)[:-1][:, :, None] * (
            target - DiscDist(self.value(imag_feat[:-1])).mode()).detach()
        actor_target = actor_target + 3e-4 * actor_ent[:-1][:, :, None]
        actor_loss = -torch.mean(weights[:-1] * actor_target)
        self.actor.requires_grad_(False)
        self.value.requires_grad_(True)
        v = DiscDist(self.value(imag_feat[:-1].detach()))
        value_loss = -v.log_prob(target.detach())
        slow_target = DiscDist(self.slow(imag_feat[:-1].detach()))
        value_loss = value_loss - v.log_prob(slow_target.mode().detach())
        value_loss = torch.mean(weights[:-1] * value_loss[:, :, None])
        self.value.requires_grad_(False)
        metrics.update(value=tensorstats(v.mode()), target=tensorstats(target), imag_reward=tensorstats(reward),
                       imag_action=tensorstats(torch.argmax(imag_action, -1)), actor_entropy=torch.mean(actor_ent).item())
        self.actor.requires_grad_(True)
        metrics["actor"] = self.actor_opt(actor_loss)
        self.actor.requires_grad_(False)
        self.value.requires_grad_(True)
        metrics["value"] = self.value_opt(value_loss)
        self.value.requires_grad_(False)
        return metrics


def synthetic(b, t):
    g = torch.Generator().manual_seed(0)
    action = F.one_hot(torch.randint(0, ACTIONS, (b, t), generator=g), ACTIONS).float()
    is_first = torch.zeros(b, t)
    is_first[:, 0] = 1.0
    return {
        "image": torch.randint(0, 256, (b, t, 64, 64, 4), dtype=torch.uint8, generator=g),
        "action": action,
        "reward": (torch.rand(b, t, generator=g) < 0.1).float(),
        "is_first": is_first,
        "cont": torch.ones(b, t),
    }


def update(wm, beh, data):
    post, metrics = wm.train_step(data)
    metrics.update(beh.train_step(post))
    return metrics


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(Path(__file__).resolve().parents[3]), help="repository root (for the presets)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--set", action="append", default=[], help="size override, e.g. model.deter=256 (repeatable)")
    ap.add_argument("--batch", type=int, help="batch size (default: the preset's replay.batch)")
    ap.add_argument("--seq", type=int, help="sequence length (default: the preset's replay.seq_len)")
    ap.add_argument("--iters", type=int, default=3, help="timed updates after one warm-up")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--label", default=None, help="case name for the output row")
    ap.add_argument("--header", action="store_true", help="print the table header first")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    cfg = load_sizes(a.root, a.preset, a.set)
    m, b = cfg["model"], cfg["behaviour"]
    bsz, seq = a.batch or cfg["replay"]["batch"], a.seq or cfg["replay"]["seq_len"]
    wm = WorldModel(m)
    beh = Behaviour(m, b, wm)
    data = synthetic(bsz, seq)
    update(wm, beh, data)
    times = []
    cpu0 = time.process_time()
    for _ in range(a.iters):
        t0 = time.perf_counter()
        update(wm, beh, data)
        times.append(time.perf_counter() - t0)
    # CPU time is the steadier figure on a shared machine (see the nets bench).
    cpu = (time.process_time() - cpu0) / a.iters
    s = sorted(times)[len(times) // 2]
    if a.header:
        print("| case | implementation | batch | sizes | s/update | updates/s | CPU s/update | peak RSS MiB |")
        print("|---|---|---|---|---|---|---|---|")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    sizes = f"deter {m['deter']} hidden {m['hidden']} stoch {m['stoch']}x{m['classes']} units {m['units']}x{m['layers']} cnn {m['cnn_depth']} H {b['horizon']}"
    print(f"| {a.label or a.preset} | torch {torch.__version__} | {bsz}×{seq} | {sizes} | {s:.3f} | {1 / s:.2f} | {cpu:.2f} | {rss:.0f} |")


if __name__ == "__main__":
    main()
