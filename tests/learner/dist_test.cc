#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace {

std::string mpirun_prefix(int ranks) {
  return "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 "
         "mpirun --oversubscribe -np " +
         std::to_string(ranks) + " ";
}

const std::string kDistMain = MCIL_BINARY_DIR "/tests/learner/dist_main";

// runs a shell command, output (stdout + stderr) into *out; returns the exit status (128 + signal
// if killed by one, so a crash never reads as exit 0).
int sh(const std::string& cmd, std::string* out) {
  namespace fs = std::filesystem;
  const std::string log =
      (fs::temp_directory_path() / ("mcil-dist-test-" + std::to_string(getpid()) + ".log")).string();
  const int rc = std::system((cmd + " > " + log + " 2>&1").c_str());
  std::ifstream f(log);
  std::stringstream s;
  s << f.rdbuf();
  *out = s.str();
  fs::remove(log);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + (WIFSIGNALED(rc) ? WTERMSIG(rc) : 0);
}

// every rank 0..r-1 of an r-rank communicator reported, with no failed check
void expect_ranks(const std::string& out, int r) {
  for (int k = 0; k < r; ++k)
    EXPECT_NE(out.find("rank " + std::to_string(k) + "/" + std::to_string(r) + ": 0 bad\n"), std::string::npos)
        << "no line from rank " << k << " of " << r << ":\n"
        << out;
}

// catches: Dist reporting a size other than 1 without mpirun (a singleton must still work).
TEST(Dist, SingleProcessWithoutMpirun) {
  std::string out;
  EXPECT_EQ(sh(kDistMain + " 1", &out), 0) << out;
  expect_ranks(out, 1);
}

// the size check itself bites: a singleton told to expect 2 ranks fails and says why.
TEST(Dist, ASingletonExpectingTwoRanksFails) {
  std::string out;
  EXPECT_EQ(sh(kDistMain + " 2", &out), 1) << out;
  EXPECT_NE(out.find("communicator has 1 rank(s), expected 2"), std::string::npos) << out;
}

// catches: mpirun launching singletons (each of size 1 passed alone), a skipped or summed
// (not averaged) allreduce.
TEST(Dist, TwoAndThreeRanksAverageExactly) {
  for (int r : {2, 3}) {
    const std::string cmd = mpirun_prefix(r) + kDistMain + " " + std::to_string(r);
    std::string out;
    EXPECT_EQ(sh(cmd, &out), 0) << cmd << "\n" << out;
    expect_ranks(out, r);
  }
}

}  // namespace
