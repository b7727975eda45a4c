#include "olivia/base/base64.hpp"

#include <array>
#include <cstdint>

namespace olivia {

namespace {
// Each byte's base64 value: 0..63 for the standard and the URL-safe alphabets,
// kSpace for the whitespace a line-wrapped encoder leaves, kPad for '=', kBad for
// anything else.
constexpr std::uint8_t kSpace = 64, kPad = 65, kBad = 255;
constexpr std::array<std::uint8_t, 256> make_table() {
  std::array<std::uint8_t, 256> t{};
  for (auto& v : t) v = kBad;
  for (int c = 'A'; c <= 'Z'; ++c)
    t[static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(c - 'A');
  for (int c = 'a'; c <= 'z'; ++c)
    t[static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(c - 'a' + 26);
  for (int c = '0'; c <= '9'; ++c)
    t[static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(c - '0' + 52);
  t['+'] = t['-'] = 62;
  t['/'] = t['_'] = 63;
  t['\n'] = t['\r'] = t[' '] = t['\t'] = kSpace;
  t['='] = kPad;
  return t;
}
constexpr auto kTable = make_table();
constexpr const char* kAlphabet =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
}  // namespace

std::string base64_encode(std::string_view in) {
  const char* tbl = kAlphabet;
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const std::uint32_t n = (static_cast<unsigned char>(in[i]) << 16) |
                            (static_cast<unsigned char>(in[i + 1]) << 8) |
                            static_cast<unsigned char>(in[i + 2]);
    out += {tbl[(n >> 18) & 63], tbl[(n >> 12) & 63], tbl[(n >> 6) & 63], tbl[n & 63]};
  }
  if (i + 1 == in.size()) {
    const std::uint32_t n = static_cast<unsigned char>(in[i]) << 16;
    out += {tbl[(n >> 18) & 63], tbl[(n >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    const std::uint32_t n =
        (static_cast<unsigned char>(in[i]) << 16) | (static_cast<unsigned char>(in[i + 1]) << 8);
    out += {tbl[(n >> 18) & 63], tbl[(n >> 12) & 63], tbl[(n >> 6) & 63], '='};
  }
  return out;
}

// Plan bodies carry ~100 KB of base64: whole quads of alphabet characters take a
// branch-light fast path; padding, whitespace and errors go through the general loop.
std::optional<std::string> base64_decode(std::string_view text, std::size_t* bad_offset) {
  auto refuse = [&](std::size_t at) -> std::optional<std::string> {
    if (bad_offset) *bad_offset = at;
    return std::nullopt;
  };
  const auto* s = reinterpret_cast<const unsigned char*>(text.data());
  const std::size_t n = text.size();
  std::string out(n / 4 * 3 + 3, '\0');
  auto* o = reinterpret_cast<unsigned char*>(out.data());
  std::size_t w = 0, i = 0;
  while (i + 4 <= n) {
    const std::uint32_t a = kTable[s[i]], b = kTable[s[i + 1]], c = kTable[s[i + 2]],
                        d = kTable[s[i + 3]];
    if ((a | b | c | d) >= 64) break;
    const std::uint32_t v = (a << 18) | (b << 12) | (c << 6) | d;
    o[w] = static_cast<unsigned char>(v >> 16);
    o[w + 1] = static_cast<unsigned char>(v >> 8);
    o[w + 2] = static_cast<unsigned char>(v);
    w += 3;
    i += 4;
  }
  std::uint32_t acc = 0;
  int bits = 0;
  std::size_t pad = 0;
  for (; i < n; ++i) {
    const std::uint8_t v = kTable[s[i]];
    if (v == kPad) {
      ++pad;
      continue;
    }
    if (v == kSpace) continue;
    if (v == kBad || pad > 0) return refuse(i);
    acc = (acc << 6) | v;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      o[w++] = static_cast<unsigned char>((acc >> bits) & 0xff);
    }
  }
  if (bits >= 6 || pad > 2) return refuse(n);
  out.resize(w);
  return out;
}

}  // namespace olivia
