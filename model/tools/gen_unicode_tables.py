#!/usr/bin/python3
"""Writes model/src/unicode_tables.cpp: the Unicode data the CLIP tokenizer needs.

Run with Debian's /usr/bin/python3; the tables follow its unicodedata version.
  * the code points that CLIP's pre-tokenisation pattern puts in [\\p{L}], in [\\p{N}],
    and in none of its classes (taken from the `regex` module, as CLIP uses it);
  * NFC pair compositions (first, second -> composed) for a light NFC;
  * a subset of the HTML5 named character references (all legacy names that may
    omit ';', plus common typographic, arrow, maths and Greek ones) and the
    numeric-reference fix-ups of Python's html.unescape;
  * the Cased and Case_Ignorable properties as Python's str.lower() uses them for the
    final-sigma rule (measured through str.lower() itself, since unicodedata lacks them);
  * simple lower-case mappings as runs, matching Python's str.lower() for every
    code point except U+0130 (whose full lower-case is two code points; the C++
    code handles it by hand).
Usage: /usr/bin/python3 model/tools/gen_unicode_tables.py > model/src/unicode_tables.cpp
"""
import html
import html.entities
import sys

import regex  # Debian's python3-regex
import unicodedata


def ranges(pred):
    out, start = [], None
    for cp in range(0x110001):
        ok = cp <= 0x10FFFF and not (0xD800 <= cp <= 0xDFFF) and pred(cp)
        if ok and start is None:
            start = cp
        elif not ok and start is not None:
            out.append((start, cp - 1))
            start = None
    return out


def lower_runs():
    pairs = []
    for cp in range(0x110000):
        if 0xD800 <= cp <= 0xDFFF or cp == 0x130:
            continue
        low = chr(cp).lower()
        if low != chr(cp):
            assert len(low) == 1, hex(cp)
            pairs.append((cp, ord(low) - cp))
    runs = []  # (first, last, stride, delta)
    i = 0
    while i < len(pairs):
        first, delta = pairs[i]
        stride, last, j = 1, first, i + 1
        if j < len(pairs) and pairs[j][1] == delta and pairs[j][0] - first in (1, 2):
            stride = pairs[j][0] - first
            while j < len(pairs) and pairs[j][1] == delta and pairs[j][0] - last == stride:
                last = pairs[j][0]
                j += 1
        else:
            j = i + 1
        runs.append((first, last, stride, delta))
        i = j
    return runs


def emit(name, items, fmt, per_line):
    print(f"const {name}[] = {{")
    for k in range(0, len(items), per_line):
        print("    " + " ".join(fmt(x) for x in items[k:k + per_line]))
    print("};")
    print(f"const std::size_t {name.split()[-1]}_size = sizeof({name.split()[-1]}) / sizeof({name.split()[-1]}[0]);\n")


def compositions():
    out = []
    for cp in range(0x110000):
        if 0xD800 <= cp <= 0xDFFF or 0xAC00 <= cp <= 0xD7A3:
            continue
        d = unicodedata.decomposition(chr(cp))
        if not d or d.startswith("<"):
            continue
        parts = [int(x, 16) for x in d.split()]
        if len(parts) == 2 and unicodedata.normalize("NFC", chr(parts[0]) + chr(parts[1])) == chr(cp):
            out.append((parts[0], parts[1], cp))
    return sorted(out)


EXTRA_ENTITIES = """apos hellip mdash ndash lsquo rsquo sbquo ldquo rdquo bdquo bull trade euro
    dagger Dagger permil prime Prime lsaquo rsaquo oline frasl larr rarr uarr darr harr
    minus le ge ne asymp infin sum prod radic thinsp ensp emsp zwj zwnj lrm rlm hearts
    spades clubs diams check cross star starf tilde circ OElig oelig Scaron scaron Yuml
    fnof""".split()
GREEK = """Alpha Beta Gamma Delta Epsilon Zeta Eta Theta Iota Kappa Lambda Mu Nu Xi Omicron
    Pi Rho Sigma Tau Upsilon Phi Chi Psi Omega""".split()


def entities():
    h = html.entities.html5
    names = {k for k in h if not k.endswith(";")}
    names |= {k + ";" for k in list(names)}
    for n in EXTRA_ENTITIES + GREEK + [g.lower() for g in GREEK] + ["sigmaf"]:
        names.add(n + ";")
    out = []
    for n in sorted(names):
        value = h[n]
        out.append((n, value))
    return out


def cstr(s):
    return '"' + "".join(f"\\{b:03o}" if b >= 0x80 or b < 0x20 or b in (0x22, 0x5C) else chr(b)
                         for b in s.encode("utf-8")) + '"'


# The pre-tokenisation classes as CLIP's pattern sees them: the `regex` module's own
# Unicode data, with IGNORECASE (which, e.g., keeps U+0345 out of every class).
RE_L = regex.compile(r"[\p{L}]", regex.IGNORECASE)
RE_N = regex.compile(r"[\p{N}]", regex.IGNORECASE)
RE_P = regex.compile(r"[^\s\p{L}\p{N}]", regex.IGNORECASE)
RE_S = regex.compile(r"\s")
letters = ranges(lambda cp: bool(RE_L.match(chr(cp))))
numbers = ranges(lambda cp: bool(RE_N.match(chr(cp))))
unmatched = ranges(lambda cp: not (RE_L.match(chr(cp)) or RE_N.match(chr(cp)) or
                                   RE_P.match(chr(cp)) or RE_S.match(chr(cp))))
runs = lower_runs()


def is_cased(ch):
    return ch.islower() or ch.isupper() or ch.istitle()


def is_case_ignorable(ch):
    # Python lowers U+03A3 to final sigma when a cased letter precedes it, skipping
    # case-ignorable characters, and none follows; probe that rule with `ch`.
    if is_cased(ch):
        return ("A\u03a3" + ch).lower()[1] == "\u03c2"
    return ("A" + ch + "\u03a3").lower()[-1] == "\u03c2"


cased = ranges(lambda cp: is_cased(chr(cp)))
case_ignorable = ranges(lambda cp: is_case_ignorable(chr(cp)))
comps = compositions()
ents = entities()
charref_fix = sorted(html._invalid_charrefs.items())
invalid_cp = ranges(lambda cp: cp in html._invalid_codepoints)

print(f"// GENERATED by model/tools/gen_unicode_tables.py from Unicode {unicodedata.unidata_version}"
      f" (unicodedata) and regex {regex.__version__}. Do not edit.")
print('#include "unicode_tables.hpp"\n')
print("namespace olivia::model::unicode {\n")
hexr = lambda r: f"{{0x{r[0]:X}, 0x{r[1]:X}}},"
emit("CodeRange kLetterRanges", letters, hexr, 5)
emit("CodeRange kNumberRanges", numbers, hexr, 5)
emit("CodeRange kUnmatchedRanges", unmatched, hexr, 5)
emit("CodeRange kCasedRanges", cased, hexr, 5)
emit("CodeRange kCaseIgnorableRanges", case_ignorable, hexr, 5)
emit("LowerRun kLowerRuns", runs, lambda r: f"{{0x{r[0]:X}, 0x{r[1]:X}, {r[2]}, {r[3]}}},", 3)
emit("Composition kCompositions", comps, lambda c: f"{{0x{c[0]:X}, 0x{c[1]:X}, 0x{c[2]:X}}},", 4)
emit("NamedEntity kNamedEntities", ents, lambda e: f"{{{cstr(e[0])}, {cstr(e[1])}}},", 4)
emit("CharRefFix kCharRefFixes", charref_fix, lambda e: f"{{0x{e[0]:X}, 0x{ord(e[1]):X}}},", 6)
emit("CodeRange kInvalidCharRefs", invalid_cp, hexr, 5)
print("}  // namespace olivia::model::unicode")
