// CLIP's text pipeline before BPE: cleanup, pre-tokenisation, byte-level alphabet.
// See the header comment of olivia/model/tokenizer.hpp for what differs from CLIP.
#include <array>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/model/tokenizer.hpp"
#include "unicode_tables.hpp"
#include "utf8.hpp"

namespace olivia::model {
namespace {

using unicode::is_letter;
using unicode::is_number;
using unicode::is_regex_space;
using unicode::is_space;
using unicode::is_unmatched;

// --- the ftfy stand-in ---------------------------------------------------------------

bool is_removed_control(char32_t c) {
  return c <= 0x08 || c == 0x0B || (c >= 0x0E && c <= 0x1F) || c == 0x7F ||
         (c >= 0x206A && c <= 0x206F) || c == 0xFEFF || (c >= 0xFFF9 && c <= 0xFFFC);
}

const char* ligature(char32_t c) {
  switch (c) {
    case 0xFB00: return "ff";
    case 0xFB01: return "fi";
    case 0xFB02: return "fl";
    case 0xFB03: return "ffi";
    case 0xFB04: return "ffl";
    case 0xFB05: return "st";
    case 0xFB06: return "st";
    case 0x0132: return "IJ";
    case 0x0133: return "ij";
    default: return nullptr;
  }
}

std::u32string fix_text_lite(const std::u32string& in) {
  std::u32string out;
  out.reserve(in.size());
  auto push = [&out](char32_t c) {
    if (!out.empty()) {
      if (char32_t composed = unicode::compose(out.back(), c)) {
        out.back() = composed;
        return;
      }
    }
    out.push_back(c);
  };
  for (char32_t c : in) {
    if (const char* lig = ligature(c)) {
      for (const char* p = lig; *p; ++p) push(static_cast<unsigned char>(*p));
      continue;
    }
    if (c >= 0xFF01 && c <= 0xFF5E) c -= 0xFEE0;  // full-width ASCII
    else if (c == 0x3000) c = ' ';
    else if (c == 0x02BC || (c >= 0x2018 && c <= 0x201B)) c = '\'';
    else if (c >= 0x201C && c <= 0x201F) c = '"';
    if (is_removed_control(c)) continue;
    push(c);
  }
  return out;
}

// --- html.unescape --------------------------------------------------------------------

const char* find_entity(const std::string& name) {
  const auto* begin = unicode::kNamedEntities;
  const auto* end = begin + unicode::kNamedEntities_size;
  const auto* it = std::lower_bound(begin, end, name, [](const unicode::NamedEntity& e,
                                                          const std::string& n) {
    return std::strcmp(e.name, n.c_str()) < 0;
  });
  return (it != end && name == it->name) ? it->value : nullptr;
}

void append_utf8_value(std::u32string& out, const char* utf8_value) {
  out += utf8::decode(utf8_value);
}

void append_charref(std::u32string& out, char32_t num) {
  for (std::size_t k = 0; k < unicode::kCharRefFixes_size; ++k) {
    if (unicode::kCharRefFixes[k].code == num) {
      out.push_back(unicode::kCharRefFixes[k].value);
      return;
    }
  }
  if ((num >= 0xD800 && num <= 0xDFFF) || num > 0x10FFFF) {
    out.push_back(utf8::kReplacement);
    return;
  }
  if (unicode::in_ranges(unicode::kInvalidCharRefs, unicode::kInvalidCharRefs_size, num)) return;
  out.push_back(num);
}

bool is_ascii_digit(char32_t c) { return c >= '0' && c <= '9'; }
int hex_value(char32_t c) {
  if (c >= '0' && c <= '9') return static_cast<int>(c - '0');
  if (c >= 'a' && c <= 'f') return static_cast<int>(c - 'a' + 10);
  if (c >= 'A' && c <= 'F') return static_cast<int>(c - 'A' + 10);
  return -1;
}

// Python's html.unescape with the entity subset in unicode_tables.cpp.
std::u32string html_unescape(const std::u32string& s) {
  std::u32string out;
  out.reserve(s.size());
  const std::size_t n = s.size();
  std::size_t i = 0;
  while (i < n) {
    if (s[i] != '&') {
      out.push_back(s[i++]);
      continue;
    }
    std::size_t j = i + 1;
    if (j < n && s[j] == '#') {
      const bool hex = j + 1 < n && (s[j + 1] == 'x' || s[j + 1] == 'X');
      std::size_t k = j + 1;
      if (!hex && k < n && is_ascii_digit(s[k])) {
        char32_t num = 0;
        for (; k < n && is_ascii_digit(s[k]); ++k)
          num = num > 0x10FFFF ? num : num * 10 + (s[k] - '0');
        if (k < n && s[k] == ';') ++k;
        append_charref(out, num);
        i = k;
        continue;
      }
      if (hex && k + 1 < n && hex_value(s[k + 1]) >= 0) {
        char32_t num = 0;
        for (k = k + 1; k < n && hex_value(s[k]) >= 0; ++k)
          num = num > 0x10FFFF ? num : num * 16 + static_cast<char32_t>(hex_value(s[k]));
        if (k < n && s[k] == ';') ++k;
        append_charref(out, num);
        i = k;
        continue;
      }
      out.push_back('&');
      ++i;
      continue;
    }
    // Named: [^\t\n\f <&#;]{1,32};?
    std::size_t k = j;
    while (k < n && k - j < 32) {
      const char32_t c = s[k];
      if (c == '\t' || c == '\n' || c == '\f' || c == ' ' || c == '<' || c == '&' || c == '#' ||
          c == ';')
        break;
      ++k;
    }
    if (k == j) {
      out.push_back('&');
      ++i;
      continue;
    }
    const std::size_t name_len = k - j;
    const bool semi = k < n && s[k] == ';';
    std::u32string name(s.substr(j, name_len));
    if (semi) name.push_back(';');
    if (const char* v = find_entity(utf8::encode(name))) {
      append_utf8_value(out, v);
      i = k + (semi ? 1 : 0);
      continue;
    }
    bool replaced = false;
    for (std::size_t x = name.size() - 1; x >= 2; --x) {  // longest legacy prefix
      if (const char* v = find_entity(utf8::encode(std::u32string_view(name).substr(0, x)))) {
        append_utf8_value(out, v);
        out.append(name, x, std::u32string::npos);
        replaced = true;
        break;
      }
    }
    if (!replaced) {
      out.push_back('&');
      out += name;
    }
    i = k + (semi ? 1 : 0);
  }
  return out;
}

// --- whitespace, lower-case -----------------------------------------------------------

std::u32string collapse_whitespace(const std::u32string& s) {
  std::u32string out;
  out.reserve(s.size());
  bool pending_space = false;
  for (char32_t c : s) {
    if (is_space(c)) {
      pending_space = true;
      continue;
    }
    if (pending_space && !out.empty()) out.push_back(' ');
    pending_space = false;
    out.push_back(c);
  }
  return out;
}

// Python's Final_Sigma context: a cased letter before (skipping case-ignorables) and
// none after.
bool is_final_sigma(const std::u32string& s, std::size_t i) {
  std::size_t j = i;
  while (j > 0 && unicode::is_case_ignorable(s[j - 1])) --j;
  if (j == 0 || !unicode::is_cased(s[j - 1])) return false;
  std::size_t k = i + 1;
  while (k < s.size() && unicode::is_case_ignorable(s[k])) ++k;
  return k == s.size() || !unicode::is_cased(s[k]);
}

std::u32string lower(const std::u32string& s) {
  std::u32string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char32_t c = s[i];
    if (c == 0x3A3) {
      out.push_back(is_final_sigma(s, i) ? 0x3C2 : 0x3C3);
    } else if (c == 0x130) {  // İ -> i + combining dot above (Python's full lower-case)
      out.push_back('i');
      out.push_back(0x307);
    } else {
      out.push_back(unicode::to_lower(c));
    }
  }
  return out;
}

// --- pre-tokenisation -----------------------------------------------------------------

// Simple case folding as the regex module's IGNORECASE applies it to ASCII literals.
char32_t fold(char32_t c) {
  if (c >= 'A' && c <= 'Z') return c + 32;
  if (c == 0x17F) return 's';  // long s folds to s
  return c;
}

bool literal_at(const std::u32string& s, std::size_t i, std::string_view lit) {
  if (s.size() - i < lit.size()) return false;
  for (std::size_t k = 0; k < lit.size(); ++k)
    if (fold(s[i + k]) != static_cast<unsigned char>(lit[k])) return false;
  return true;
}

}  // namespace

std::string clip_clean_text(std::string_view text) {
  std::u32string s = fix_text_lite(utf8::decode(text));
  s = html_unescape(html_unescape(s));
  return utf8::encode(lower(collapse_whitespace(s)));
}

std::vector<std::string> clip_pretokenize(std::string_view cleaned) {
  static constexpr std::string_view kContractions[] = {"'s", "'t", "'re", "'ve", "'m", "'ll", "'d"};
  const std::u32string s = utf8::decode(cleaned);
  std::vector<std::string> out;
  const std::size_t n = s.size();
  std::size_t i = 0;
  auto emit = [&](std::size_t from, std::size_t to) {
    out.push_back(utf8::encode(std::u32string_view(s).substr(from, to - from)));
    i = to;
  };
  while (i < n) {
    if (literal_at(s, i, kStartOfText)) { emit(i, i + kStartOfText.size()); continue; }
    if (literal_at(s, i, kEndOfText)) { emit(i, i + kEndOfText.size()); continue; }
    if (s[i] == '\'') {
      bool matched = false;
      for (std::string_view c : kContractions) {
        if (literal_at(s, i, c)) {
          emit(i, i + c.size());
          matched = true;
          break;
        }
      }
      if (matched) continue;
    }
    const char32_t c = s[i];
    std::size_t j = i + 1;
    if (is_letter(c)) {
      while (j < n && is_letter(s[j])) ++j;
      emit(i, j);
    } else if (is_number(c)) {
      emit(i, j);
    } else if (!is_regex_space(c) && !is_unmatched(c)) {
      while (j < n && !is_regex_space(s[j]) && !is_unmatched(s[j]) && !is_letter(s[j]) &&
             !is_number(s[j]))
        ++j;
      emit(i, j);
    } else {
      ++i;
    }
  }
  return out;
}

char32_t clip_byte_to_unicode(std::uint8_t b) {
  static const std::array<char32_t, 256> table = [] {
    std::array<char32_t, 256> t{};
    char32_t next = 256;
    for (int v = 0; v < 256; ++v) {
      const bool printable = (v >= '!' && v <= '~') || (v >= 0xA1 && v <= 0xAC) || (v >= 0xAE);
      t[v] = printable ? static_cast<char32_t>(v) : next++;
    }
    return t;
  }();
  return table[b];
}

std::string clip_byte_encode(std::string_view bytes) {
  std::string out;
  out.reserve(bytes.size() * 2);
  for (char ch : bytes) utf8::append(out, clip_byte_to_unicode(static_cast<std::uint8_t>(ch)));
  return out;
}

}  // namespace olivia::model
