#!/usr/bin/env python3
"""Times the SC-CLIP encoders in PyTorch (the reference of tests/model/parity) and in
C++ (`olivia bench encoders --model DIR`) on the SAME weights, alternating in one run,
and prints JSON with both timings (best of the rounds; wall-clock "ms" and process CPU
time "cpu_ms", which is steadier on a shared machine) and the ratios (torch / C++).
Run it with OpenBLAS for torch: LD_LIBRARY_PATH=/usr/lib/x86_64-linux-gnu/openblas-pthread

  /usr/bin/python3 bench/encoders_torch.py --olivia build/release/client/olivia \
      --config lite --batch 1 --threads 1 --iters 50 --rounds 3
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "model", "parity"))
import clip_reference as ref  # noqa: E402

PRESETS = {
    # must match olivia::model::ClipConfig::preset
    "lite": dict(embed_dim=128, image_resolution=64, vision_patch_size=8, vision_width=128, vision_layers=4,
                 context_length=248, vocab_size=4096, text_width=128, text_layers=4),
    "vitb16": dict(embed_dim=512, image_resolution=224, vision_patch_size=16, vision_width=768, vision_layers=12,
                   context_length=248, vocab_size=49408, text_width=512, text_layers=12),
}


def time_ms(fn, warmup, iters):
    """(wall ms, process CPU ms) per call."""
    for _ in range(warmup):
        fn()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(iters):
        fn()
    return ((time.perf_counter() - t0) * 1000.0 / iters, (time.process_time() - c0) * 1000.0 / iters)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--olivia", required=True, help="path to the olivia CLI")
    ap.add_argument("--config", default="lite", choices=sorted(PRESETS))
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3, help="alternating torch / C++ rounds; best of each")
    ap.add_argument("--text-len", type=int, default=77)
    ap.add_argument("--skip-text", action="store_true")
    ap.add_argument("--warmup", type=int, default=2)
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    cfg = PRESETS[args.config]
    torch.manual_seed(0)
    model = ref.Clip(cfg).eval()
    ref.randomise(model, 1)
    work = tempfile.mkdtemp(prefix="olivia-bench-")
    ref.save_safetensors(os.path.join(work, "model.safetensors"), model.state_dict())

    b, r = args.batch, cfg["image_resolution"]
    images = torch.randn(b, 3, r, r)
    v = cfg["vocab_size"]
    rng = np.random.default_rng(0)
    toks = np.zeros((b, cfg["context_length"]), dtype=np.int64)
    toks[:, 0] = v - 2
    toks[:, 1:args.text_len - 1] = rng.integers(1, v - 2, size=(b, args.text_len - 2))
    toks[:, args.text_len - 1] = v - 1
    full = torch.tensor(toks)                 # CLIP pads every caption to the context (248)
    short = torch.tensor(toks[:, :args.text_len])  # same result (causal mask), less work
    short_model = ref.Clip(dict(cfg, context_length=args.text_len)).eval()
    sd = model.state_dict()
    sd["positional_embedding"] = sd["positional_embedding"][:args.text_len]
    sd["positional_embedding_res"] = sd["positional_embedding_res"][:args.text_len]
    short_model.load_state_dict(sd)

    res = {}

    def add(key, wall_cpu, per):
        res.setdefault(key, []).append(wall_cpu[0] / per)
        res.setdefault(key.replace("_ms_", "_cpu_ms_"), []).append(wall_cpu[1] / per)

    for _ in range(args.rounds):
        with torch.inference_mode():
            add("torch_image_ms_per_item", time_ms(lambda: model.encode_image(images), args.warmup, args.iters), b)
            if not args.skip_text:
                add("torch_text_full_ctx_ms_per_item", time_ms(lambda: model.encode_text(full), args.warmup, args.iters), b)
                add("torch_text_ms_per_item", time_ms(lambda: short_model.encode_text(short), args.warmup, args.iters), b)
        out = subprocess.run([args.olivia, "bench", "encoders", "--model", work, "--batch", str(b),
                              "--iters", str(args.iters), "--threads", str(args.threads),
                              "--text-len", str(2 if args.skip_text else args.text_len),
                              "--warmup", str(args.warmup)], check=True, capture_output=True, text=True)
        j = json.loads(out.stdout)
        for k in ("image_ms_per_item", "text_ms_per_item", "image_cpu_ms_per_item", "text_cpu_ms_per_item"):
            res.setdefault("cpp_" + k, []).append(j[k])
    best = {k: min(vals) for k, vals in res.items() if vals}
    for kind in ("ms", "cpu_ms"):
        best[f"image_speedup_{kind}"] = best[f"torch_image_{kind}_per_item"] / best[f"cpp_image_{kind}_per_item"]
        if not args.skip_text:
            best[f"text_speedup_{kind}"] = best[f"torch_text_{kind}_per_item"] / best[f"cpp_text_{kind}_per_item"]
            best[f"text_speedup_vs_full_ctx_{kind}"] = (best[f"torch_text_full_ctx_{kind}_per_item"] /
                                                       best[f"cpp_text_{kind}_per_item"])
    best.update(config=args.config, batch=b, threads=args.threads, iters=args.iters, rounds=args.rounds,
                text_len=args.text_len, torch=torch.__version__)
    print(json.dumps(best, indent=1))


if __name__ == "__main__":
    main()
