"""One training step of M²S-Net and of M²S-GAN in PyTorch, timed: the reference for
`conductor-train bench`.

The networks are the ones conductor trains with burn (models/src/m2snet, generator,
discriminator), written here in PyTorch with the same shapes and layers; the steps are the same
losses and optimisers (Adam for M²S-Net; RMSprop, critic iterations and the WGAN-GP penalty for
M²S-GAN — here by PyTorch's double backward, conductor's by a directional difference).

usage: train_reference.py --threads N --runs R --m2snet-batch B --clip-s C --gan-batch B
       --window-s W --critic-iterations K  ->  JSON {m2snet_step_s: [...], gan_step_s: [...]}
"""
import argparse
import json
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class ResLayer(nn.Module):
    def __init__(self, c_in, c_out, skip):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, 3)
        self.bn = nn.BatchNorm2d(c_out)
        self.skip = skip
        self.project = (
            nn.Sequential(nn.Conv2d(c_in, c_out, 1), nn.BatchNorm2d(c_out))
            if skip and c_in != c_out
            else None
        )

    def forward(self, x):
        out = F.relu(self.bn(self.conv(F.pad(x, (1, 1, 1, 1), mode="reflect"))))
        if self.project is not None:
            return out + self.project(x)
        return out + x if self.skip else out


class MusicEncoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.groups = nn.ModuleList([
            nn.Sequential(ResLayer(1, 16, False), ResLayer(16, 16, True), ResLayer(16, 16, True)),
            nn.Sequential(ResLayer(16, 32, True), ResLayer(32, 32, True)),
            nn.Sequential(ResLayer(32, 32, True), ResLayer(32, 32, True)),
        ])
        self.pools = nn.ModuleList([
            nn.MaxPool2d(5, (1, 2), 2), nn.MaxPool2d(5, (3, 2), 2), nn.MaxPool2d(3, (1, 2), 1),
        ])
        self.project = nn.Sequential(nn.Conv1d(512, 64, 1), nn.BatchNorm1d(64))

    def forward(self, mel):  # (N, T90, 128) -> (N, T30, 64)
        h = mel.unsqueeze(1)
        for group, pool in zip(self.groups, self.pools):
            h = pool(group(h))
        n, c, t, f = h.shape
        h = h.transpose(1, 2).reshape(n, t, c * f).transpose(1, 2)
        return self.project(h).transpose(1, 2)


BONES = [(0, 1), (0, 2), (1, 3), (2, 4), (0, 5), (0, 6), (5, 6), (5, 7), (7, 9), (6, 8),
         (8, 10), (11, 12), (5, 11), (6, 12)]


def adjacency():
    a = torch.eye(13)
    for i, j in BONES:
        a[i, j] = a[j, i] = 1.0
    return a / a.sum(0, keepdim=True)


class StGcnLayer(nn.Module):
    def __init__(self, c_in, residual):
        super().__init__()
        self.gcn = nn.Conv2d(c_in, 32, 1)
        self.tcn = nn.Sequential(nn.BatchNorm2d(32), nn.ReLU(), nn.Conv2d(32, 32, (3, 1), padding=(1, 0)),
                                 nn.BatchNorm2d(32))
        self.residual = residual

    def forward(self, x, a):
        h = torch.einsum("nctv,vw->nctw", self.gcn(x), a)
        h = self.tcn(h)
        return F.relu(h + x if self.residual else h)


class MotionEncoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("a", adjacency())
        self.data_bn = nn.BatchNorm1d(26)
        self.layers = nn.ModuleList([StGcnLayer(2 if i == 0 else 32, i > 0) for i in range(10)])
        self.importance = nn.ParameterList([nn.Parameter(torch.ones(13, 13)) for _ in range(10)])
        self.project = nn.Sequential(nn.Conv1d(416, 64, 1), nn.BatchNorm1d(64))

    def forward(self, motion):  # (N, T, 13, 2) -> (N, T, 64)
        n, t, v, c = motion.shape
        x = self.data_bn(motion.reshape(n, t, v * c).transpose(1, 2))
        h = x.reshape(n, v, c, t).permute(0, 2, 3, 1)
        for layer, importance in zip(self.layers, self.importance):
            h = layer(h, self.a * importance)
        h = h.transpose(1, 2).reshape(n, t, 32 * v).transpose(1, 2)
        return self.project(h).transpose(1, 2)


class M2SNet(nn.Module):
    def __init__(self):
        super().__init__()
        self.music = MusicEncoder()
        self.motion = MotionEncoder()
        self.fuse = nn.Sequential(nn.Conv1d(128, 64, 1), nn.ReLU(), nn.Conv1d(64, 64, 1), nn.ReLU(),
                                  nn.Conv1d(64, 1, 1), nn.Sigmoid())

    def pair(self, hx, hy):
        return self.fuse(torch.cat([hx, hy], 2).transpose(1, 2)).squeeze(1)


class Block(nn.Module):
    def __init__(self, c_in, d):
        super().__init__()
        self.d = d
        self.conv1 = nn.utils.parametrizations.weight_norm(nn.Conv1d(c_in, 64, 5, dilation=d))
        self.conv2 = nn.utils.parametrizations.weight_norm(nn.Conv1d(64, 64, 5, dilation=d))
        self.bn1, self.bn2 = nn.BatchNorm1d(64), nn.BatchNorm1d(64)
        self.down = nn.Conv1d(c_in, 64, 1) if c_in != 64 else None

    def forward(self, x):
        p = 2 * self.d
        h = F.relu(self.bn1(self.conv1(F.pad(x, (p, p), mode="reflect"))))
        h = F.relu(self.bn2(self.conv2(F.pad(h, (p, p), mode="reflect"))))
        h = F.avg_pool1d(h, 3, 1, 1, count_include_pad=True)
        return F.relu(h + (self.down(x) if self.down is not None else x))


class Generator(nn.Module):
    def __init__(self):
        super().__init__()
        layers = [(8, 16, 3, 1, 1), (16, 16, 11, 5, 3), (16, 32, 5, 3, 1), (32, 64, 6, 2, 2)]
        self.noise = nn.ModuleList([nn.ConvTranspose1d(i, o, k, s, p) for i, o, k, s, p in layers])
        self.noise_bn = nn.BatchNorm1d(64)
        self.blocks = nn.Sequential(*[Block(128 if i == 0 else 64, d) for i, d in enumerate([1, 2, 4, 8, 16, 32])])
        self.linear = nn.Linear(64, 64)
        self.head = nn.Sequential(nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 26),
                                  nn.Sigmoid())

    def forward(self, codes, noise):  # (N, T, 64), (N, S, 8) -> (N, T, 13, 2)
        z = noise.transpose(1, 2)
        for layer in self.noise:
            z = F.relu(layer(z))
        z = self.noise_bn(z)
        h = self.blocks(torch.cat([codes.transpose(1, 2), z], 1))
        out = self.head(self.linear(h.transpose(1, 2)))
        return out.reshape(out.shape[0], out.shape[1], 13, 2)


class Stages(nn.Module):
    def __init__(self, c_out, groups):
        super().__init__()
        self.convs = nn.ModuleList([nn.Conv1d(26 if i == 0 else c_out, c_out, 5, padding=2, groups=groups)
                                    for i in range(3)])
        self.strides = [3, 2, 2]

    def forward(self, x):
        for conv, s in zip(self.convs, self.strides):
            x = F.max_pool1d(F.relu(conv(x)), 5, s)
        return x


class Critic(nn.Module):
    def __init__(self):
        super().__init__()
        self.joints = Stages(104, 13)
        self.spatial = Stages(64, 1)
        self.dense = nn.Sequential(nn.Linear(168, 32), nn.ReLU(), nn.Linear(32, 32), nn.ReLU(), nn.Linear(32, 1))

    def forward(self, motion):
        n, t = motion.shape[:2]
        x = motion.reshape(n, t, 26).transpose(1, 2)
        h = torch.cat([self.joints(x), self.spatial(x)], 1).transpose(1, 2)
        return self.dense(h).squeeze(2).mean(1)


def median(values):
    values = sorted(values)
    return values[len(values) // 2]


def time_steps(step, runs):
    step()  # warm-up
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    return times


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--m2snet-batch", type=int, default=4)
    p.add_argument("--clip-s", type=int, default=5)
    p.add_argument("--gan-batch", type=int, default=8)
    p.add_argument("--window-s", type=int, default=10)
    p.add_argument("--critic-iterations", type=int, default=5)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)

    net = M2SNet()
    adam = torch.optim.Adam(net.parameters(), lr=1e-3)
    b, c = a.m2snet_batch, a.clip_s
    mel = [torch.rand(b, 90 * c, 128) for _ in range(2)]
    motion = [torch.rand(b, 30 * c, 13, 2) for _ in range(2)]
    bce = nn.BCELoss()

    def m2snet_step():
        adam.zero_grad()
        hx = [net.music(m) for m in mel]
        hy = [net.motion(m) for m in motion]
        one, zero = torch.ones(b), torch.zeros(b)
        loss = (bce(net.pair(hx[0], hy[0]).mean(1), one) + bce(net.pair(hx[0], hy[1]).mean(1), zero)
                + bce(net.pair(hx[1], hy[1]).mean(1), one) + bce(net.pair(hx[1], hy[0]).mean(1), zero))
        loss.backward()
        adam.step()

    g, d, e = Generator(), Critic(), MotionEncoder().eval()
    for q in e.parameters():
        q.requires_grad_(False)
    opt_g = torch.optim.RMSprop(g.parameters(), lr=5e-4)
    opt_d = torch.optim.RMSprop(d.parameters(), lr=5e-4)
    n, w = a.gan_batch, a.window_s
    codes, real_moves = torch.rand(n, 30 * w, 64), torch.rand(n, 30 * w, 64)
    real = torch.rand(n, 30 * w, 13, 2)

    def gan_step():
        fake = g(codes, torch.randn(n, w, 8))
        for _ in range(a.critic_iterations):
            opt_d.zero_grad()
            alpha = torch.rand(n, 1, 1, 1)
            mixed = (alpha * real + (1 - alpha) * fake.detach()).requires_grad_(True)
            grad, = torch.autograd.grad(d(mixed).sum(), mixed, create_graph=True)
            penalty = ((grad.flatten(1).norm(dim=1) - 1) ** 2).mean()
            loss = d(fake.detach()).mean() - d(real).mean() + 10 * penalty
            loss.backward()
            opt_d.step()
        opt_g.zero_grad()
        loss = -d(fake).mean() + 0.05 * (e(fake) - real_moves).abs().mean()
        loss.backward()
        opt_g.step()

    print(json.dumps({
        "torch": torch.__version__,
        "threads": a.threads,
        "m2snet_step_s": time_steps(m2snet_step, a.runs),
        "gan_step_s": time_steps(gan_step, a.runs),
    }))


if __name__ == "__main__":
    main()
