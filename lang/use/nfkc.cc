// NFKC as in Unicode Standard Annex #15: decompose (compatibility), reorder non-starters by combining
// class, then compose primary composites. tables come from tools/gen_nfkc_tables.py.
#include "lang/use/nfkc.h"

#include <algorithm>
#include <cstdint>

namespace mcil::use {
namespace {
#include "lang/use/nfkc_tables.inc"

// hangul syllables are composed/decomposed arithmetically (Unicode §3.12).
constexpr uint32_t kSBase = 0xAC00, kLBase = 0x1100, kVBase = 0x1161, kTBase = 0x11A7;
constexpr uint32_t kLCount = 19, kVCount = 21, kTCount = 28, kNCount = kVCount * kTCount, kSCount = kLCount * kNCount;

uint8_t ccc(char32_t c) {
  if (c < 0x300) return 0;  // fast path: nothing below U+0300 combines
  auto it = std::upper_bound(std::begin(kCccRuns), std::end(kCccRuns), uint32_t(c),
                             [](uint32_t v, const CccRun& r) { return v < r.first; });
  if (it == std::begin(kCccRuns)) return 0;
  --it;
  return c <= it->last ? it->ccc : 0;
}

void decompose(char32_t c, std::u32string& out) {
  if (c >= kSBase && c < kSBase + kSCount) {
    const uint32_t s = c - kSBase;
    out.push_back(kLBase + s / kNCount);
    out.push_back(kVBase + (s % kNCount) / kTCount);
    if (s % kTCount) out.push_back(kTBase + s % kTCount);
    return;
  }
  if (c >= 0xA0) {  // nothing below U+00A0 decomposes
    auto it = std::lower_bound(std::begin(kDecomp), std::end(kDecomp), uint32_t(c),
                               [](const DecompEntry& e, uint32_t v) { return e.cp < v; });
    if (it != std::end(kDecomp) && it->cp == c) {
      const uint32_t off = it->off_len >> 5, len = it->off_len & 31;
      out.append(kDecompPool + off, len);
      return;
    }
  }
  out.push_back(c);
}

// the primary composite of (a, b), or 0.
char32_t compose(char32_t a, char32_t b) {
  if (a >= kLBase && a < kLBase + kLCount && b >= kVBase && b < kVBase + kVCount)
    return kSBase + ((a - kLBase) * kVCount + (b - kVBase)) * kTCount;
  if (a >= kSBase && a < kSBase + kSCount && (a - kSBase) % kTCount == 0 && b > kTBase && b < kTBase + kTCount)
    return a + (b - kTBase);
  auto it = std::lower_bound(std::begin(kCompose), std::end(kCompose), std::pair<uint32_t, uint32_t>(a, b),
                             [](const ComposeEntry& e, const std::pair<uint32_t, uint32_t>& v) {
                               return e.a < v.first || (e.a == v.first && e.b < v.second);
                             });
  if (it != std::end(kCompose) && it->a == a && it->b == b) return it->c;
  return 0;
}

}  // namespace

const char* unicode_version() { return kUnicodeVersion; }

std::u32string utf8_decode(std::string_view s) {
  std::u32string out;
  out.reserve(s.size());
  size_t i = 0;
  const auto* p = reinterpret_cast<const unsigned char*>(s.data());
  while (i < s.size()) {
    const unsigned char b = p[i];
    int len = b < 0x80 ? 1 : (b >> 5) == 6 ? 2 : (b >> 4) == 14 ? 3 : (b >> 3) == 30 ? 4 : 0;
    char32_t c = len == 1 ? b : len == 2 ? (b & 0x1F) : len == 3 ? (b & 0x0F) : (b & 0x07);
    bool ok = len > 0 && i + len <= s.size();
    for (int k = 1; ok && k < len; ++k) {
      if ((p[i + k] & 0xC0) != 0x80)
        ok = false;
      else
        c = (c << 6) | (p[i + k] & 0x3F);
    }
    // reject overlong forms, surrogates and values past U+10FFFF.
    static constexpr char32_t kMin[5] = {0, 0, 0x80, 0x800, 0x10000};
    if (ok && (c < kMin[len] || c > 0x10FFFF || (c >= 0xD800 && c <= 0xDFFF))) ok = false;
    if (!ok) {
      out.push_back(0xFFFD);
      // skip the bad lead byte and the continuation bytes after it.
      ++i;
      for (int k = 1; k < 4 && i < s.size() && (p[i] & 0xC0) == 0x80; ++k) ++i;
      continue;
    }
    out.push_back(c);
    i += len;
  }
  return out;
}

std::string utf8_encode(std::u32string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char32_t c : s) {
    if (c < 0x80) {
      out.push_back(char(c));
    } else if (c < 0x800) {
      out.push_back(char(0xC0 | (c >> 6)));
      out.push_back(char(0x80 | (c & 0x3F)));
    } else if (c < 0x10000) {
      out.push_back(char(0xE0 | (c >> 12)));
      out.push_back(char(0x80 | ((c >> 6) & 0x3F)));
      out.push_back(char(0x80 | (c & 0x3F)));
    } else {
      out.push_back(char(0xF0 | (c >> 18)));
      out.push_back(char(0x80 | ((c >> 12) & 0x3F)));
      out.push_back(char(0x80 | ((c >> 6) & 0x3F)));
      out.push_back(char(0x80 | (c & 0x3F)));
    }
  }
  return out;
}

std::u32string nfkc(std::u32string_view s) {
  // 1. full compatibility decomposition.
  std::u32string d;
  d.reserve(s.size() + 8);
  for (char32_t c : s) decompose(c, d);
  // 2. canonical ordering: stable sort of each run of non-starters by combining class.
  for (size_t i = 0; i < d.size();) {
    if (ccc(d[i]) == 0) {
      ++i;
      continue;
    }
    size_t j = i;
    while (j < d.size() && ccc(d[j]) != 0) ++j;
    std::stable_sort(d.begin() + i, d.begin() + j, [](char32_t a, char32_t b) { return ccc(a) < ccc(b); });
    i = j;
  }
  // 3. canonical composition: a character joins the last starter when nothing between them blocks
  // it (last_cc == 0: it follows the starter directly; last_cc < cc: only lower classes between).
  std::u32string out;
  out.reserve(d.size());
  size_t starter = std::u32string::npos;
  int last_cc = -1;  // class of the last character appended; -1 before any
  for (char32_t c : d) {
    const int cc = ccc(c);
    if (starter != std::u32string::npos && (last_cc < cc || last_cc == 0)) {
      if (char32_t p = compose(out[starter], c)) {
        out[starter] = p;
        continue;
      }
    }
    if (cc == 0) starter = out.size();
    last_cc = cc;
    out.push_back(c);
  }
  return out;
}

}  // namespace mcil::use
