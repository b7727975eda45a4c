#!/usr/bin/env python3
"""Parity test: the C++ TPN forward (voxelisation, LiDAR encoder with five residual
blocks, goal encoder, projections, MHAB Eq. 5-6 with 32 heads, TFH with K GRUs)
against an independent PyTorch reference on the same random weights. Trajectories
within 1e-4 (max abs). Safetensors are written and read by hand (8-byte header
length + JSON header + raw little-endian data). Exit 0 pass, 1 fail, 77 no torch."""
import argparse
import json
import os
import subprocess
import sys
import tempfile

try:
    import numpy as np
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
except ImportError:
    print("SKIP: PyTorch/numpy not available")
    sys.exit(77)

CFG = dict(embed_dim=16, channels=64, heads=32, ffn_hidden=48, image_tokens=3, goal_hidden=16,
           bev_cells=8, bev_range=4.0, z_max=2.0, lidar_channels=8, lidar_groups=4, lidar_blocks=5,
           k=5, horizon=10, dt=0.4, step_scale=0.5)
B, NPTS = 3, 400


# The hand-written safetensors reader/writer is shared with the CLIP parity test.
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from clip_reference import load_safetensors, save_safetensors  # noqa: E402


class Block(nn.Module):
    def __init__(self, c, g):
        super().__init__()
        self.conv1 = nn.Conv2d(c, c, 3, 1, 1, bias=False)
        self.gn1 = nn.GroupNorm(g, c)
        self.conv2 = nn.Conv2d(c, c, 3, 1, 1, bias=False)
        self.gn2 = nn.GroupNorm(g, c)

    def forward(self, x):
        h = F.relu(self.gn1(self.conv1(x)))
        return F.relu(x + self.gn2(self.conv2(h)))


class Lidar(nn.Module):
    def __init__(self, c):
        super().__init__()
        t = c["bev_cells"] // 2
        self.stem = nn.Conv2d(4, c["lidar_channels"], 3, 2, 1)
        self.blocks = nn.ModuleList([Block(c["lidar_channels"], c["lidar_groups"]) for _ in range(c["lidar_blocks"])])
        self.proj = nn.Linear(c["lidar_channels"], c["channels"])
        self.pos_embed = nn.Parameter(torch.zeros(t * t, c["channels"]))

    def forward(self, bev):  # (B, 4, G, G), H = gy, W = gx
        x = F.relu(self.stem(bev))
        for b in self.blocks:
            x = b(x)
        x = x.flatten(2).transpose(1, 2)  # (B, S, Cl), s = y*T + x
        return self.proj(x) + self.pos_embed


class Mhab(nn.Module):
    def __init__(self, c, heads, hidden):
        super().__init__()
        self.attn = nn.MultiheadAttention(c, heads, batch_first=True)
        self.ln1 = nn.LayerNorm(c)
        self.ln2 = nn.LayerNorm(c)
        self.ffn1 = nn.Linear(c, hidden)
        self.ffn2 = nn.Linear(hidden, c)

    def forward(self, q, m):
        qa = self.ln1(q + self.attn(q, m, m, need_weights=False)[0])  # Eq. 5
        return self.ln2(qa + self.ffn2(F.relu(self.ffn1(qa))))       # Eq. 6


class Tfh(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.c = c
        self.gru = nn.ModuleList([nn.GRU(2, c["channels"], batch_first=True) for _ in range(c["k"])])
        self.head = nn.ModuleList([nn.Linear(c["channels"], 3) for _ in range(c["k"])])

    def forward(self, q):  # (B, C)
        hz, b = self.c["horizon"], q.shape[0]
        t = torch.arange(1, hz + 1, dtype=torch.float32) / hz
        x = torch.stack([t, torch.ones(hz)], 1).unsqueeze(0).expand(b, hz, 2).contiguous()
        outs = []
        for g, h in zip(self.gru, self.head):
            hs, _ = g(x, q.unsqueeze(0).contiguous())
            d = self.c["step_scale"] * h(hs)               # (B, hz, 3) deltas in frame 0
            poses = torch.cat([torch.zeros(b, 1, 3), torch.cumsum(d, 1)], 1)
            outs.append(poses.reshape(b, -1))
        return outs


class Tpn(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.c = c
        C = c["channels"]
        self.lidar = Lidar(c)
        self.img_proj = nn.Linear(c["embed_dim"], c["image_tokens"] * C)
        self.goal_ffn = nn.Linear(5, c["goal_hidden"])
        self.goal_proj = nn.Linear(c["goal_hidden"], C)
        self.query = nn.Parameter(torch.zeros(1, C))
        self.mhab = nn.ModuleDict({k: Mhab(C, c["heads"], c["ffn_hidden"]) for k in ("image", "lidar", "goal")})
        self.tfh = Tfh(c)

    def forward(self, img, bev, goal):
        b, C = img.shape[0], self.c["channels"]
        ei = self.img_proj(img).reshape(b, self.c["image_tokens"], C)
        el = self.lidar(bev)
        g = torch.stack([goal[:, 0] / 5, goal[:, 1] / 5, torch.cos(goal[:, 2]), torch.sin(goal[:, 2]),
                         torch.hypot(goal[:, 0], goal[:, 1]) / 5], 1)
        eg = self.goal_proj(F.relu(self.goal_ffn(g))).unsqueeze(1)
        q = self.query.expand(b, 1, C)
        q = self.mhab["image"](q, ei)
        q = self.mhab["lidar"](q, el)
        q = self.mhab["goal"](q, eg)
        return self.tfh(q.squeeze(1))


def voxelize(points, c):  # points (B, N, 3) float32 -> (B, 4, G, G)
    g, r = c["bev_cells"], np.float32(c["bev_range"])
    cell = np.float32(2.0) * r / np.float32(g)
    out = np.zeros((points.shape[0], 4, g, g), dtype=np.float32)
    for b in range(points.shape[0]):
        cnt = np.zeros((g, g)); s = np.zeros((g, g), np.float32)
        zmax = np.full((g, g), -np.inf, np.float32); zmin = np.full((g, g), np.inf, np.float32)
        for x, y, z in points[b]:
            if not z <= np.float32(c["z_max"]):
                continue
            fx, fy = (x + r) / cell, (y + r) / cell
            if not (fx >= 0 and fy >= 0 and fx < g and fy < g):
                continue
            ix, iy = int(fx), int(fy)
            cnt[iy, ix] += 1; s[iy, ix] += z
            zmax[iy, ix] = max(zmax[iy, ix], z); zmin[iy, ix] = min(zmin[iy, ix], z)
        m = cnt > 0
        out[b, 0][m] = np.log1p(cnt[m]); out[b, 1][m] = s[m] / cnt[m]
        out[b, 2][m] = zmax[m]; out[b, 3][m] = zmin[m]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--helper", required=True)
    ap.add_argument("--keep")
    args = ap.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(1)
    model = Tpn(CFG)
    with torch.no_grad():  # random weights everywhere, norms and biases included
        for name, p in model.named_parameters():
            p.copy_(torch.randn_like(p) * (0.3 if p.dim() > 1 else 0.2) + (1.0 if name.endswith(("ln1.weight", "ln2.weight", "gn1.weight", "gn2.weight")) else 0.0))
    rng = np.random.default_rng(3)
    img = torch.tensor(rng.standard_normal((B, CFG["embed_dim"])), dtype=torch.float32)
    pts = rng.uniform([-4.5, -4.5, -0.1], [4.5, 4.5, 2.3], size=(B, NPTS, 3)).astype(np.float32)
    goal = torch.tensor(rng.uniform([-2, -5, -3], [9, 5, 3], size=(B, 3)), dtype=torch.float32)
    work = args.keep or tempfile.mkdtemp(prefix="olivia-tpn-parity-")
    os.makedirs(work, exist_ok=True)
    with open(os.path.join(work, "config.json"), "w") as f:
        json.dump(CFG, f)
    save_safetensors(os.path.join(work, "tpn.safetensors"), {"tpn." + k: v for k, v in model.state_dict().items()})
    save_safetensors(os.path.join(work, "inputs.safetensors"),
                     {"image_emb": img, "points": torch.tensor(pts.reshape(B, -1)), "goal": goal})
    out = os.path.join(work, "out.safetensors")
    r = subprocess.run([args.helper, os.path.join(work, "config.json"), os.path.join(work, "tpn.safetensors"),
                        os.path.join(work, "inputs.safetensors"), out])
    if r.returncode != 0:
        print("FAIL: helper exited with", r.returncode)
        return 1
    got = load_safetensors(out)
    bev = voxelize(pts, CFG)
    with torch.no_grad():
        want = model(img, torch.tensor(bev), goal)
    ok = True
    bev_cl = bev.transpose(0, 2, 3, 1).reshape(-1, 4)
    d = float(np.abs(got["bev"] - bev_cl).max())
    print(f"bev max abs diff {d:.3g}")
    ok &= d <= 1e-5
    for k in range(CFG["k"]):
        d = float(np.abs(got[f"traj.{k}"] - want[k].numpy()).max())
        scale = float(np.abs(want[k].numpy()).max())
        print(f"trajectory {k}: max abs diff {d:.3g} (max |value| {scale:.3g})")
        ok &= d <= 1e-4
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
