// unicode helpers for the sentence-encoder tokenizer: utf-8 decoding and NFKC normalization.
#pragma once
#include <cstdint>
#include <string>
#include <string_view>

namespace mcil::use {

// utf-8 -> code points; each invalid or truncated sequence becomes U+FFFD (as a browser decoder does).
std::u32string utf8_decode(std::string_view s);
std::string utf8_encode(std::u32string_view s);

// NFKC (compatibility decomposition, canonical ordering, canonical composition), with tables from
// the Unicode version in unicode_version(). the reference tokenizer uses String.normalize("NFKC") of
// its JavaScript engine, whose Unicode version may be newer: characters assigned after ours pass
// through unchanged.
std::u32string nfkc(std::u32string_view s);
const char* unicode_version();

}  // namespace mcil::use
