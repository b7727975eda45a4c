#!/usr/bin/env python3
"""Parity test: the C++ SC-CLIP encoders and losses against a PyTorch reference on
the same random CLIP-layout weights. Embeddings within 1e-4; the gradient of every
tensor for the SC-CLIP loss (Eq. 3) and the SIT loss (Eq. 4) within 1e-3 relative
(max |C++ - torch| / max |torch| per tensor). Exit 0 pass, 1 fail, 77 no torch.
--plain-clip77: a plain CLIP checkpoint instead (77 positions, no positional_embedding_res,
no config.json), captions up to 60 tokens: the C++ loader must run it at the context it
has, embeddings within 1e-4 of PyTorch (the Long-CLIP stretch is only done on request)."""
import argparse
import os
import subprocess
import sys
import tempfile

try:
    import numpy as np
    import torch
except ImportError:
    print("SKIP: PyTorch/numpy not available")
    sys.exit(77)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import clip_reference as ref  # noqa: E402

CFG = dict(embed_dim=64, image_resolution=32, vision_patch_size=8, vision_width=128, vision_layers=2,
           context_length=248, vocab_size=300, text_width=128, text_layers=2, pos_keep=20)
BATCH = 36  # > 33 so PCE really projects (embed_dim 64 > 32 components)


def tokens(rng, batch, lo, hi, ctx, vocab):
    out = np.zeros((batch, ctx), dtype=np.int64)
    for i in range(batch):
        n = int(rng.integers(lo, hi + 1))
        out[i, 0] = vocab - 2  # start
        out[i, 1:n - 1] = rng.integers(1, vocab - 2, size=n - 2)
        out[i, n - 1] = vocab - 1  # end (largest id)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--helper", required=True)
    ap.add_argument("--keep", help="keep the work directory here")
    ap.add_argument("--plain-clip77", action="store_true", help="a plain 77-position CLIP checkpoint")
    args = ap.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(1)
    cfg = dict(CFG, context_length=77) if args.plain_clip77 else CFG
    model = ref.Clip(cfg)
    ref.randomise(model, 1)
    state = model.state_dict()
    if args.plain_clip77:
        # CLIP has one table: the reference's Long-CLIP masks then add up to it
        with torch.no_grad():
            model.positional_embedding_res.copy_(model.positional_embedding)
        state = {k: v for k, v in model.state_dict().items() if k != "positional_embedding_res"}
    rng = np.random.default_rng(2)
    images = torch.tensor(rng.standard_normal((BATCH, 3, 32, 32)), dtype=torch.float32)
    tl = tokens(rng, BATCH, 8, 60, cfg["context_length"], cfg["vocab_size"])  # many > 20 tokens
    ts = tokens(rng, BATCH, 4, 18, cfg["context_length"], cfg["vocab_size"])

    work = args.keep or tempfile.mkdtemp(prefix="olivia-parity-")
    os.makedirs(work, exist_ok=True)
    ref.save_safetensors(os.path.join(work, "model.safetensors"), state)
    lmax_l, lmax_s = int((tl > 0).sum(1).max()), int((ts > 0).sum(1).max())
    ref.save_safetensors(os.path.join(work, "inputs.safetensors"), {
        "images": images,
        "text_long": torch.tensor(tl[:, :lmax_l], dtype=torch.float32),
        "text_short": torch.tensor(ts[:, :lmax_s], dtype=torch.float32)})
    out_path = os.path.join(work, "out.safetensors")
    r = subprocess.run([args.helper, work, os.path.join(work, "inputs.safetensors"), out_path])
    if r.returncode != 0:
        print("FAIL: helper exited with", r.returncode)
        return 1
    got = ref.load_safetensors(out_path)

    failures = []

    def check(name, a, b, tol, relative):
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        b = np.asarray(b, dtype=np.float64).reshape(-1)
        diff = np.abs(a - b).max() if a.size else 0.0
        scale = max(np.abs(b).max(), 1e-12) if relative else 1.0
        err = diff / scale
        if not err <= tol:
            failures.append(f"{name}: error {err:.3g} > {tol}")
        return err

    tl_t, ts_t = torch.tensor(tl), torch.tensor(ts)
    with torch.no_grad():
        ei = torch.nn.functional.normalize(model.encode_image(images), dim=-1)
        et = torch.nn.functional.normalize(model.encode_text(tl_t), dim=-1)
    e1 = check("image_embeddings", got["image_embeddings"], ei.numpy(), 1e-4, False)
    e2 = check("text_embeddings", got["text_embeddings"], et.numpy(), 1e-4, False)
    print(f"embeddings: image max abs err {e1:.2e}, text {e2:.2e}")
    if args.plain_clip77:  # the gradients are checked on the Long-CLIP layout (the default run)
        if failures:
            print("FAIL:\n  " + "\n  ".join(failures))
            return 1
        print("PASS")
        return 0

    worst = {}
    for loss_name in ("sc", "sit"):
        model.zero_grad()
        img = model.encode_image(images)
        t1 = model.encode_text(tl_t)
        if loss_name == "sc":
            loss = ref.sc_clip_loss(img, t1, model.encode_text(ts_t), model.logit_scale)
        else:
            loss = ref.sit_loss(img, t1, model.logit_scale)
        loss.backward()
        check(f"{loss_name}_loss", got[f"{loss_name}_loss"], loss.item(), 1e-4, True)
        worst[loss_name] = (0.0, "")
        for name, p in model.named_parameters():
            key = f"{loss_name}.grad.{name}"
            if loss_name == "sit" and name == "logit_scale":
                continue
            if key not in got:
                failures.append(f"{key}: missing from the C++ output")
                continue
            g = p.grad if p.grad is not None else torch.zeros_like(p)
            err = check(key, got[key], g.numpy(), 1e-3, True)
            if err > worst[loss_name][0]:
                worst[loss_name] = (err, name)
        print(f"{loss_name}: loss torch {loss.item():.6f} C++ {float(got[loss_name + '_loss'].reshape(-1)[0]):.6f}; "
              f"worst gradient rel err {worst[loss_name][0]:.2e} ({worst[loss_name][1]})")
    if failures:
        print("FAIL:\n  " + "\n  ".join(failures))
        return 1
    print("PASS")
    return 0


if __name__ == "__main__":
    sys.exit(main())
