// `mcil phrases` end to end: counts, listing, vocabulary file, errors.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

#include "lang/tokenizer.h"

namespace {

struct CmdResult {
  int rc;
  std::string out;
};

CmdResult run(const std::string& args) {
  const std::string cmd = std::string(MCIL_BINARY_DIR) + "/mcil phrases " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  CmdResult r{-1, ""};
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int st = pclose(p);
  r.rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

bool have_binary() { return std::filesystem::exists(std::string(MCIL_BINARY_DIR) + "/mcil"); }

TEST(PhrasesCli, CountsAndListings) {
  if (!have_binary()) GTEST_SKIP() << "mcil binary not built";
  CmdResult c = run("--list test --count");
  ASSERT_EQ(c.rc, 0) << c.out;
  EXPECT_NE(c.out.find("test: 486 instructions"), std::string::npos) << c.out;
  CmdResult l = run("--list test --task open_drawer");
  ASSERT_EQ(l.rc, 0);
  EXPECT_EQ(std::count(l.out.begin(), l.out.end(), '\n'), 27);
  EXPECT_EQ(l.out.rfind("open_drawer\t", 0), 0u);
  // deterministic from one process to the next.
  EXPECT_EQ(run("--list ood_syn").out, run("--list ood_syn").out);
}

TEST(PhrasesCli, WritesALoadableVocabulary) {
  if (!have_binary()) GTEST_SKIP() << "mcil binary not built";
  const std::string path = std::string(MCIL_BINARY_DIR) + "/tmp_cli_vocab/vocab.txt";
  CmdResult r = run("--write-vocab " + path + " --set lang.vocab_size=300");
  ASSERT_EQ(r.rc, 0) << r.out;
  const auto tok = mcil::lang::Tokenizer::load(path);
  EXPECT_EQ(tok.vocab_size(), 300);
  std::filesystem::remove_all(std::filesystem::path(path).parent_path());
}

TEST(PhrasesCli, BadFlagsAreNamed) {
  if (!have_binary()) GTEST_SKIP() << "mcil binary not built";
  CmdResult a = run("--list validation");
  EXPECT_NE(a.rc, 0);
  EXPECT_NE(a.out.find("validation"), std::string::npos) << a.out;
  CmdResult b = run("--list train --task fly");
  EXPECT_NE(b.rc, 0);
  EXPECT_NE(b.out.find("fly"), std::string::npos) << b.out;
}

}  // namespace
