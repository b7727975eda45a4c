"""A PyTorch reference of OpenAI CLIP's architecture (written from the architecture
description in shared/design/ARCHITECTURE.md, not from CLIP's code), with
Long-CLIP's 248 text positions, the SC-CLIP loss (Eq. 3) and the SIT loss (Eq. 4),
plus a minimal safetensors reader/writer (struct + json + numpy).

State-dict names follow CLIP: visual.conv1.weight, visual.class_embedding, ...
"""
import json
import struct

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


# ---- safetensors (no safetensors module) ------------------------------------
def save_safetensors(path, tensors):
    header, blobs, off = {}, [], 0
    for name in sorted(tensors):
        a = np.ascontiguousarray(tensors[name].detach().cpu().numpy().astype(np.float32))
        b = a.tobytes()
        header[name] = {"dtype": "F32", "shape": list(a.shape), "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)


def load_safetensors(path):
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8:8 + n])
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        assert info["dtype"] == "F32", name
        b, e = info["data_offsets"]
        out[name] = np.frombuffer(data[8 + n + b:8 + n + e], dtype=np.float32).reshape(info["shape"])
    return out


# ---- modules -----------------------------------------------------------------
class QuickGELU(nn.Module):
    def forward(self, x):
        return x * torch.sigmoid(1.702 * x)


class Block(nn.Module):
    """Pre-LN residual block: x += attn(ln_1(x)); x += mlp(ln_2(x))."""

    def __init__(self, width, heads):
        super().__init__()
        self.ln_1 = nn.LayerNorm(width, eps=1e-5)
        self.attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.ln_2 = nn.LayerNorm(width, eps=1e-5)
        self.mlp = nn.Sequential()
        self.mlp.add_module("c_fc", nn.Linear(width, 4 * width))
        self.mlp.add_module("gelu", QuickGELU())
        self.mlp.add_module("c_proj", nn.Linear(4 * width, width))

    def forward(self, x, mask=None):
        h = self.ln_1(x)
        x = x + self.attn(h, h, h, need_weights=False, attn_mask=mask)[0]
        return x + self.mlp(self.ln_2(x))


class Transformer(nn.Module):
    def __init__(self, width, layers, heads):
        super().__init__()
        self.resblocks = nn.ModuleList([Block(width, heads) for _ in range(layers)])

    def forward(self, x, mask=None):
        for b in self.resblocks:
            x = b(x, mask)
        return x


class Visual(nn.Module):
    def __init__(self, res, patch, width, layers, heads, embed):
        super().__init__()
        g = res // patch
        self.conv1 = nn.Conv2d(3, width, patch, stride=patch, bias=False)
        self.class_embedding = nn.Parameter(torch.randn(width) * width ** -0.5)
        self.positional_embedding = nn.Parameter(torch.randn(g * g + 1, width) * width ** -0.5)
        self.ln_pre = nn.LayerNorm(width)
        self.transformer = Transformer(width, layers, heads)
        self.ln_post = nn.LayerNorm(width)
        self.proj = nn.Parameter(torch.randn(width, embed) * width ** -0.5)

    def forward(self, x):
        x = self.conv1(x).flatten(2).transpose(1, 2)  # (B, g*g, W)
        cls = self.class_embedding.expand(x.shape[0], 1, -1)
        x = torch.cat([cls, x], dim=1) + self.positional_embedding
        x = self.transformer(self.ln_pre(x))
        return self.ln_post(x[:, 0, :]) @ self.proj


class Clip(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.visual = Visual(cfg["image_resolution"], cfg["vision_patch_size"], cfg["vision_width"],
                             cfg["vision_layers"], cfg["vision_width"] // 64, cfg["embed_dim"])
        w, ctx = cfg["text_width"], cfg["context_length"]
        self.token_embedding = nn.Embedding(cfg["vocab_size"], w)
        self.positional_embedding = nn.Parameter(torch.randn(ctx, w) * 0.01)
        self.positional_embedding_res = nn.Parameter(torch.randn(ctx, w) * 0.01)
        self.transformer = Transformer(w, cfg["text_layers"], w // 64)
        self.ln_final = nn.LayerNorm(w)
        self.text_projection = nn.Parameter(torch.randn(w, cfg["embed_dim"]) * w ** -0.5)
        self.logit_scale = nn.Parameter(torch.tensor(float(np.log(1 / 0.07))))
        keep = cfg.get("pos_keep", 20)
        m1 = torch.zeros(ctx, 1)
        m1[:keep] = 1
        self.register_buffer("mask1", m1, persistent=False)
        self.register_buffer("mask2", 1 - m1, persistent=False)
        causal = torch.full((ctx, ctx), float("-inf")).triu(1)
        self.register_buffer("causal", causal, persistent=False)

    def encode_image(self, images):
        return self.visual(images)

    def encode_text(self, tokens):
        """tokens (B, ctx) long, zero-padded to the full context as CLIP does."""
        x = self.token_embedding(tokens)
        # Long-CLIP: mask1 * positional_embedding + mask2 * positional_embedding_res
        x = x + self.positional_embedding * self.mask1 + self.positional_embedding_res * self.mask2
        x = self.transformer(x, self.causal)
        x = self.ln_final(x)
        eot = tokens.argmax(dim=-1)
        return x[torch.arange(x.shape[0]), eot] @ self.text_projection


def randomise(model, seed):
    """Random non-trivial values in every tensor (LN weights near 1)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.state_dict().items():
            r = torch.randn(p.shape, generator=g)
            if "ln_" in name and name.endswith("weight"):
                p.copy_(1.0 + 0.2 * r)
            elif name == "logit_scale":
                p.fill_(2.0)
            elif p.dim() >= 2:
                p.copy_(r * p.shape[-1] ** -0.5)
            else:
                p.copy_(0.1 * r)


def pce(x, k=32):
    """Long-CLIP's PCA of the batch (centre, SVD, keep k, reconstruct). The basis is
    a stop-gradient (torch.no_grad), the mean is differentiated."""
    if x.shape[0] <= k + 1 or x.shape[1] <= k:
        return x
    mean = x.mean(dim=0, keepdim=True)
    with torch.no_grad():
        _, _, vh = torch.linalg.svd((x - mean).double(), full_matrices=False)
        basis = vh[:k].T.float()
    return (x - mean) @ basis @ basis.T + mean


def sc_clip_loss(img, tl, ts, logit_scale, smoothing=0.1):
    """Eq. 3 in Long-CLIP's symmetric form."""
    img = F.normalize(img, dim=-1)
    tl = F.normalize(tl, dim=-1)
    ts = F.normalize(ts, dim=-1)
    img_s = F.normalize(pce(img), dim=-1)
    s = logit_scale.exp()
    labels = torch.arange(img.shape[0])

    def sym(a, b):
        lg = s * a @ b.T
        return (F.cross_entropy(lg, labels, label_smoothing=smoothing) +
                F.cross_entropy(lg.T, labels, label_smoothing=smoothing)) / 2

    return sym(img, tl) + sym(img_s, ts)


def sit_loss(img, txt, logit_scale):
    """Eq. 4: image -> text CE over the batch's texts, summed, temperature frozen."""
    img = F.normalize(img, dim=-1)
    txt = F.normalize(txt, dim=-1)
    lg = logit_scale.detach().exp() * img @ txt.T
    return F.cross_entropy(lg, torch.arange(img.shape[0]), reduction="sum")
