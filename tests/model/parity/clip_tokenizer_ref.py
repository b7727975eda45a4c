#!/usr/bin/python3
"""Independent Python reference of CLIP's tokenizer algorithm, for the C++ parity test.

Written from the description of CLIP's SimpleTokenizer (bytes_to_unicode alphabet,
vocab = bytes, bytes + "</w>", merges, <|startoftext|>, <|endoftext|>; cleanup, the
pre-tokenisation pattern, BPE by merge rank, truncation with eot last). ftfy is not
available, so fix_text_lite() stands in for ftfy.fix_text with the same steps as the C++
(model/src/clip_text.cpp), except that it uses the real unicodedata NFC and the full
html.unescape: the C++ light NFC and entity subset are checked against the real thing.

Run with Debian's /usr/bin/python3 and python3-regex:
  clip_tokenizer_ref.py --merges merges.txt --corpus in.jsonl --out out.jsonl
                        [--context 77] [--sweep]
in.jsonl has one {"text": ...} per line; out.jsonl gets one line per text with
"text", "ids" (encode) and "tokens" (tokenize to --context). --sweep appends texts that
put (nearly) every code point of planes 0 and 1 in letter, digit, punctuation and
contraction positions.
"""
import argparse
import html
import json
import re
import sys
import unicodedata

import regex

PATTERN = regex.compile(
    r"""<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+""",
    regex.IGNORECASE)
SOT, EOT, EOW = "<|startoftext|>", "<|endoftext|>", "</w>"

LIGATURES = {0xFB00: "ff", 0xFB01: "fi", 0xFB02: "fl", 0xFB03: "ffi", 0xFB04: "ffl",
             0xFB05: "st", 0xFB06: "st", 0x0132: "IJ", 0x0133: "ij"}


def removed_control(c):
    return (c <= 0x08 or c == 0x0B or 0x0E <= c <= 0x1F or c == 0x7F or 0x206A <= c <= 0x206F
            or c == 0xFEFF or 0xFFF9 <= c <= 0xFFFC)


def fix_text_lite(text, nfc=lambda s: unicodedata.normalize("NFC", s)):
    out = []
    for ch in text:
        c = ord(ch)
        if c in LIGATURES:
            out.append(LIGATURES[c])
            continue
        if 0xFF01 <= c <= 0xFF5E:
            c -= 0xFEE0
        elif c == 0x3000:
            c = 0x20
        elif c == 0x02BC or 0x2018 <= c <= 0x201B:
            c = ord("'")
        elif 0x201C <= c <= 0x201F:
            c = ord('"')
        if removed_control(c):
            continue
        out.append(chr(c))
    return nfc("".join(out))


def clean(text):
    text = fix_text_lite(text)
    text = html.unescape(html.unescape(text)).strip()
    text = re.sub(r"\s+", " ", text).strip()
    return text.lower()


def byte_alphabet():
    printable = [b for b in range(256) if 0x21 <= b <= 0x7E or 0xA1 <= b <= 0xAC or b >= 0xAE]
    mapping, extra = {}, 0
    for b in range(256):
        if b in printable:
            mapping[b] = chr(b)
        else:
            mapping[b] = chr(256 + extra)
            extra += 1
    # CLIP's vocab order is the printable bytes first, then the rest.
    order = printable + [b for b in range(256) if b not in printable]
    return mapping, order


class Reference:
    def __init__(self, merges_path):
        with open(merges_path, encoding="utf-8") as f:
            lines = f.read().split("\n")[1:]
        merges = [tuple(line.split(" ")) for line in lines if line]
        self.byte_map, order = byte_alphabet()
        self.byte_unmap = {v: k for k, v in self.byte_map.items()}
        vocab = [self.byte_map[b] for b in order]
        vocab += [v + EOW for v in vocab]
        vocab += [a + b for a, b in merges]
        vocab += [SOT, EOT]
        self.vocab = vocab
        self.ids = {}
        for i, v in enumerate(vocab):
            self.ids[v] = i
        self.rank = {}
        for r, pair in enumerate(merges):
            self.rank[pair] = r
        self.memo = {SOT: [SOT], EOT: [EOT]}

    def bpe(self, token):
        if token in self.memo:
            return self.memo[token]
        symbols = list(token[:-1]) + [token[-1] + EOW]
        while len(symbols) > 1:
            candidates = [(self.rank[p], p) for p in zip(symbols, symbols[1:]) if p in self.rank]
            if not candidates:
                break
            _, (left, right) = min(candidates)
            merged, k = [], 0
            while k < len(symbols):
                if k + 1 < len(symbols) and symbols[k] == left and symbols[k + 1] == right:
                    merged.append(left + right)
                    k += 2
                else:
                    merged.append(symbols[k])
                    k += 1
            symbols = merged
        self.memo[token] = symbols
        return symbols

    def encode(self, text):
        ids = []
        for piece in PATTERN.findall(clean(text)):
            mapped = "".join(self.byte_map[b] for b in piece.encode("utf-8"))
            ids.extend(self.ids[s] for s in self.bpe(mapped))
        return ids

    def tokenize(self, text, context):
        toks = [self.ids[SOT]] + self.encode(text) + [self.ids[EOT]]
        if len(toks) > context:
            toks = toks[:context]
            toks[-1] = self.ids[EOT]
        return toks + [0] * (context - len(toks))

    def decode(self, ids):
        text = "".join(self.vocab[i] for i in ids)
        data = bytearray(self.byte_unmap[c] for c in text)
        return data.decode("utf-8", errors="replace").replace(EOW, " ")


def pair_nfc(s):
    """The C++ light NFC: compose adjacent canonical pairs only."""
    out = []
    for ch in s:
        if out:
            joined = unicodedata.normalize("NFC", out[-1] + ch)
            if len(joined) == 1 and unicodedata.decomposition(joined) and \
                    [int(x, 16) for x in unicodedata.decomposition(joined).split()] == \
                    [ord(out[-1]), ord(ch)]:
                out[-1] = joined
                continue
        out.append(ch)
    return "".join(out)


def sweep_texts():
    groups = []
    for c in list(range(0x20000)) + list(range(0x20000, 0x110000, 4099)):
        if 0xD800 <= c <= 0xDFFF:
            continue
        ch = chr(c)
        g = f"a{ch}b {ch}{ch}1{ch}'s{ch} x{ch}"
        if unicodedata.normalize("NFC", g) != pair_nfc(g):
            continue  # needs reordering or singleton decompositions: not claimed
        groups.append(g)
    return [" ".join(groups[k:k + 16]) for k in range(0, len(groups), 16)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--merges", required=True)
    ap.add_argument("--corpus", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--context", type=int, default=77)
    ap.add_argument("--sweep", action="store_true")
    args = ap.parse_args()
    ref = Reference(args.merges)
    with open(args.corpus, encoding="utf-8") as f:
        texts = [json.loads(line)["text"] for line in f if line.strip()]
    if args.sweep:
        texts += sweep_texts()
    with open(args.out, "w", encoding="utf-8") as out:
        for t in texts:
            ids = ref.encode(t)
            row = {"text": t, "ids": ids, "tokens": ref.tokenize(t, args.context),
                   "decoded": ref.decode(ids)}
            out.write(json.dumps(row, ensure_ascii=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
